//! `sortie`: can this quadrotor fly this mission on this battery, with what margin?
//!
//! Exit codes: 0 success (or feasible), 1 infeasible (`check`), 2 any input error
//! (message on stderr naming the file and the line or field).

/// `println!` that never panics: a closed stdout (e.g. `sortie … | head`) is not an error
/// worth a panic, so write errors are ignored.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

mod check;
mod fleet;
mod inputs;
mod optimize;
mod plots;
mod progress;
mod replay;
mod simulate;
mod validate;
mod validate_set;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use sortie_energy::BatteryModel;

#[derive(Parser)]
#[command(
    name = "sortie",
    version,
    about = "Quadrotor energy: pre-flight feasibility and least-charge speed profiles"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Battery model on the command line.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum Battery {
    /// Second-order Thévenin equivalent circuit (paper eq. 1–4).
    Thevenin,
    /// Constant terminal voltage N_s × 3.7 V (Table II's baseline).
    Constant,
}

impl From<Battery> for BatteryModel {
    fn from(b: Battery) -> Self {
        match b {
            Battery::Thevenin => BatteryModel::Thevenin,
            Battery::Constant => BatteryModel::Constant,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run the electrical model on recorded or synthetic rotor inputs.
    Simulate {
        /// Vehicle file (TOML), e.g. missions/vehicles/quad-4s2p.toml.
        #[arg(long)]
        vehicle: PathBuf,
        /// Inputs CSV: t_s, rpm_1..rpm_N, torque_nm_1..torque_nm_N [, i_payload_a, i_fcs_a].
        #[arg(long)]
        inputs: PathBuf,
        /// Battery model.
        #[arg(long, value_enum, default_value_t = Battery::Thevenin)]
        battery: Battery,
        /// Repeat the inputs as a lap until the battery is empty (or another stop).
        #[arg(long)]
        repeat_until_empty: bool,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
        /// Write every N-th row of the per-step CSV (and always the last); 1 = all.
        #[arg(long, value_name = "N", default_value_t = 1)]
        timeseries_every: usize,
    },
    /// Reproduce the paper's Table II and Figure 3: a NeuroBEM log replayed as a lap until
    /// the battery is empty, with the constant-voltage and Thévenin battery models.
    Replay {
        /// NeuroBEM log (CSV with named columns; `mot 1..4` in rad/s).
        #[arg(long)]
        log: PathBuf,
        /// APC performance file (PER3_*.dat) whose static curve gives the rotor torque.
        #[arg(long)]
        prop: PathBuf,
        /// Vehicle file; default: the built-in Table I vehicle (missions/vehicles/paper-quad.toml).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Vehicle mass for the thrust fit [kg]; default: the vehicle file's mass_kg.
        #[arg(long)]
        mass_kg: Option<f64>,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a fleet study (or one shard of it): samples.csv, samples.parquet,
    /// summary.json and plots.
    Fleet {
        /// Study file (TOML), e.g. missions/fleet-demo.toml.
        study: PathBuf,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
        /// Run only shard K of N (K = 1..N): samples i with i % N == K − 1.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Merge shard folders of one study into what an unsharded run writes.
    FleetMerge {
        /// Shard folders (each written by `sortie fleet --shard K/N`).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
    },
    /// Compare the model with a logged flight: a NeuroBEM log (measured rotor speeds) or
    /// a Matrice 100 delivery log (measured battery current and voltage), recognised
    /// from the file.
    Validate {
        /// The log (CSV, or .csv.gz for Matrice 100 logs).
        #[arg(long)]
        log: PathBuf,
        /// Vehicle file, e.g. missions/vehicles/neurobem-quad.toml or m100.toml.
        #[arg(long)]
        vehicle: PathBuf,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
    },
    /// Replay and pre-flight prediction of every Matrice 100 log in a folder (in
    /// parallel): flights.csv, summary.json and plots; `--fit` identifies mass, drag
    /// area and R0 on the training split (flight number ≡ 0 mod 3).
    ValidateSet {
        /// Folder of Matrice 100 logs (.csv or .csv.gz).
        dir: PathBuf,
        /// Vehicle file, e.g. missions/vehicles/m100.toml.
        #[arg(long)]
        vehicle: PathBuf,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
        /// Fit mass, drag area and R0 on the training flights; report both.
        #[arg(long)]
        fit: bool,
    },
    /// Pre-flight feasibility: fly a mission file through trajectory, flatness, rotors
    /// and the electrical model; exit 0 feasible, 1 infeasible, 2 input error.
    Check {
        /// Mission file (TOML), e.g. missions/survey.toml.
        mission: PathBuf,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
        /// Repeat the mission as a lap until the reserve, the cut-off or saturation.
        #[arg(long)]
        endurance: bool,
        /// Fly this speed profile (a `profile.csv` written by `sortie optimize`) along
        /// the mission's path instead of the mission's own timing.
        #[arg(long)]
        profile: Option<PathBuf>,
        /// Write every N-th row of the timeseries.csv (and always the last); 1 = all.
        #[arg(long, value_name = "N", default_value_t = 1)]
        timeseries_every: usize,
    },
    /// Least-charge (or least-time) speed profile along the mission's path, with
    /// V_B ≥ cut-off: sequential convex programming (Clarabel SOCPs) judged by the full
    /// simulation, against the best constant speed, the time-optimal profile and the
    /// mission's own plan; exit 0 feasible, 1 infeasible, 2 input error.
    Optimize {
        /// Mission file (TOML), e.g. missions/delivery.toml.
        mission: PathBuf,
        /// Results folder (written atomically).
        #[arg(long)]
        out: PathBuf,
        /// What to minimize.
        #[arg(long, value_enum, default_value_t = ObjectiveArg::Charge)]
        objective: ObjectiveArg,
        /// Total flight time limit [s] (holds included).
        #[arg(long)]
        deadline_s: Option<f64>,
        /// Grid points along the whole path (at most 20 000).
        #[arg(long, default_value_t = 500)]
        grid: usize,
        /// Write every N-th row of the per-step trajectory.csv (and always the last); 1 = all.
        #[arg(long, value_name = "N", default_value_t = 1)]
        timeseries_every: usize,
    },
}

/// `--objective` of `sortie optimize`.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum ObjectiveArg {
    /// Least consumed charge.
    Charge,
    /// Least flight time.
    Time,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Fleet studies and repeated evaluations reuse freed columns (no result changes).
    sortie_planner::memory::retain_freed_memory();
    let result = match cli.command {
        Command::Simulate {
            vehicle,
            inputs,
            battery,
            repeat_until_empty,
            out,
            timeseries_every,
        } => simulate::run_cmd(
            &vehicle,
            &inputs,
            battery.into(),
            repeat_until_empty,
            &out,
            timeseries_every,
        ),
        Command::Replay {
            log,
            prop,
            vehicle,
            mass_kg,
            out,
        } => replay::run_cmd(replay::Args {
            log: &log,
            prop: &prop,
            vehicle: vehicle.as_deref(),
            mass_kg,
            out: &out,
        }),
        Command::Validate { log, vehicle, out } => validate::run_cmd(&log, &vehicle, &out),
        Command::ValidateSet {
            dir,
            vehicle,
            out,
            fit,
        } => validate_set::run_cmd(&dir, &vehicle, &out, fit),
        Command::Check {
            mission,
            out,
            endurance,
            profile,
            timeseries_every,
        } => check::run_cmd(
            &mission,
            endurance,
            &out,
            profile.as_deref(),
            timeseries_every,
        ),
        Command::Optimize {
            mission,
            out,
            objective,
            deadline_s,
            grid,
            timeseries_every,
        } => optimize::run_cmd(optimize::Args {
            mission: &mission,
            out: &out,
            objective: match objective {
                ObjectiveArg::Charge => sortie_planner::profile::mission::Objective::Charge,
                ObjectiveArg::Time => sortie_planner::profile::mission::Objective::Time,
            },
            deadline_s,
            grid,
            timeseries_every,
        }),
        Command::Fleet {
            study,
            out,
            shard,
            threads,
        } => fleet::run_cmd(&study, &out, shard.as_deref(), threads),
        Command::FleetMerge { dirs, out } => fleet::merge_cmd(&dirs, &out),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
