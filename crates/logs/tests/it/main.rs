//! Integration tests of `sortie-logs` through its public API, in one test binary.

mod data_apc;
mod data_neurobem;
mod dataflash_reader;
mod flight_log_formats;
mod m100_reader;
mod ulog_fixture;
mod ulog_reader;
