//! CSV and JSON result writers.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use serde::Serialize;

use crate::error::{ReportError, Result};

/// Formats a finite `f64` as the shortest decimal string that parses back to the
/// identical bits.
///
/// Plain notation (Rust's `{}`) is used when `1e-5 <= |v| < 1e16` or `v == 0`,
/// otherwise exponent notation (Rust's `{:e}`, e.g. `1.5e-7`, `2e20`); both are
/// shortest round-trip representations, so `format_f64(v).parse::<f64>() == v`
/// bit for bit (including `-0`). Non-finite input is formatted as `NaN`, `inf`,
/// `-inf`, but the writers never get that far: they refuse non-finite values.
pub fn format_f64(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-5..1e16).contains(&a) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// One column of a [`Table`].
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// Floating-point values, written with [`format_f64`]; must be finite.
    F64(Vec<f64>),
    /// Unsigned integers (counts, indices).
    U64(Vec<u64>),
    /// Signed integers.
    I64(Vec<i64>),
    /// Text (for example an `end_reason` column); quoted by CSV rules when needed.
    Str(Vec<String>),
}

impl Column {
    /// Number of rows.
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::U64(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::Str(v) => v.len(),
        }
    }

    /// `true` if the column has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn cell(&self, row: usize) -> String {
        match self {
            Column::F64(v) => format_f64(v[row]),
            Column::U64(v) => v[row].to_string(),
            Column::I64(v) => v[row].to_string(),
            Column::Str(v) => v[row].clone(),
        }
    }
}

impl From<Vec<f64>> for Column {
    fn from(v: Vec<f64>) -> Self {
        Column::F64(v)
    }
}
impl From<&[f64]> for Column {
    fn from(v: &[f64]) -> Self {
        Column::F64(v.to_vec())
    }
}
impl From<Vec<u64>> for Column {
    fn from(v: Vec<u64>) -> Self {
        Column::U64(v)
    }
}
impl From<Vec<usize>> for Column {
    fn from(v: Vec<usize>) -> Self {
        Column::U64(v.into_iter().map(|x| x as u64).collect())
    }
}
impl From<Vec<i64>> for Column {
    fn from(v: Vec<i64>) -> Self {
        Column::I64(v)
    }
}
impl From<Vec<String>> for Column {
    fn from(v: Vec<String>) -> Self {
        Column::Str(v)
    }
}
impl From<Vec<&str>> for Column {
    fn from(v: Vec<&str>) -> Self {
        Column::Str(v.into_iter().map(str::to_owned).collect())
    }
}

/// A columnar table written as CSV with a header row.
///
/// All columns must have the same length and float columns must be finite;
/// both are checked when the column is pushed, so a `Table` is always writable.
///
/// ```
/// # fn main() -> sortie_report::Result<()> {
/// let mut t = sortie_report::Table::new();
/// t.push_column("t_s", vec![0.0, 0.5])?
///     .push_column("i_batt_a", vec![12.25, 13.0])?
///     .push_column("end_reason", vec!["", "cutoff"])?;
/// assert_eq!(t.to_csv_string()?, "t_s,i_batt_a,end_reason\n0,12.25,\n0.5,13,cutoff\n");
/// # Ok(()) }
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    columns: Vec<(String, Column)>,
}

impl Table {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a column.
    ///
    /// Errors if the name is already used, the length differs from the first
    /// column, or a float is NaN/infinite (the error names the column and row).
    pub fn push_column(
        &mut self,
        name: impl Into<String>,
        column: impl Into<Column>,
    ) -> Result<&mut Self> {
        let name = name.into();
        let column = column.into();
        if self.columns.iter().any(|(n, _)| *n == name) {
            return Err(ReportError::DuplicateColumn(name));
        }
        if let Some((first, c0)) = self.columns.first() {
            if c0.len() != column.len() {
                return Err(ReportError::LengthMismatch {
                    column: name,
                    first: first.clone(),
                    expected: c0.len(),
                    found: column.len(),
                });
            }
        }
        if let Column::F64(v) = &column {
            if let Some((row, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(ReportError::NonFinite {
                    column: name,
                    row,
                    value,
                });
            }
        }
        self.columns.push((name, column));
        Ok(self)
    }

    /// Number of data rows (0 for a table without columns).
    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.len())
    }

    /// Number of columns.
    pub fn n_columns(&self) -> usize {
        self.columns.len()
    }

    /// The column called `name`, if any.
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }

    fn write_to<W: Write>(&self, w: W) -> std::result::Result<W, csv::Error> {
        let mut wr = csv::WriterBuilder::new()
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(w);
        if !self.columns.is_empty() {
            wr.write_record(self.columns.iter().map(|(n, _)| n.as_str()))?;
        }
        let mut record: Vec<String> = Vec::with_capacity(self.columns.len());
        for row in 0..self.n_rows() {
            record.clear();
            record.extend(self.columns.iter().map(|(_, c)| c.cell(row)));
            wr.write_record(&record)?;
        }
        wr.into_inner()
            .map_err(|e| csv::Error::from(e.into_error()))
    }

    /// The CSV text (header + rows, `\n` line endings).
    pub fn to_csv_string(&self) -> Result<String> {
        let bytes = self
            .write_to(Vec::new())
            .map_err(|e| ReportError::Serialize {
                path: "<memory>".into(),
                message: e.to_string(),
            })?;
        String::from_utf8(bytes).map_err(|e| ReportError::Serialize {
            path: "<memory>".into(),
            message: e.to_string(),
        })
    }

    /// Writes the CSV file at `path` (created or truncated).
    pub fn write_csv(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let file = File::create(path).map_err(|e| ReportError::io("creating", path, e))?;
        let w = self
            .write_to(BufWriter::new(file))
            .map_err(|e| ReportError::Serialize {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        finish(w, path)
    }
}

fn finish(mut w: BufWriter<File>, path: &Path) -> Result<()> {
    w.flush().map_err(|e| ReportError::io("writing", path, e))?;
    w.into_inner()
        .map_err(|e| ReportError::io("writing", path, e.into_error()))?
        .sync_all()
        .map_err(|e| ReportError::io("writing", path, e))
}

/// Writes `value` as pretty-printed JSON (2-space indent, trailing newline).
///
/// serde_json silently writes NaN and infinities as `null`; this function
/// refuses them instead, naming the jq-style key path (e.g. `.legs[3].energy_j`).
/// Output is deterministic as long as the value's `Serialize` is (avoid
/// `HashMap`; use `BTreeMap`).
pub fn write_json(path: impl AsRef<Path>, value: &impl Serialize) -> Result<()> {
    let path = path.as_ref();
    check_finite(value).map_err(|e| match e {
        ProbeError::NonFinite { key_path, value } => ReportError::NonFiniteJson { key_path, value },
        ProbeError::Custom(message) => ReportError::Serialize {
            path: path.to_path_buf(),
            message,
        },
    })?;
    let file = File::create(path).map_err(|e| ReportError::io("creating", path, e))?;
    let mut w = BufWriter::new(file);
    serde_json::to_writer_pretty(&mut w, value).map_err(|e| ReportError::Serialize {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    w.write_all(b"\n")
        .map_err(|e| ReportError::io("writing", path, e))?;
    finish(w, path)
}

// ---------------------------------------------------------------------------
// A serializer that only walks the value looking for non-finite floats.

#[derive(Debug)]
enum ProbeError {
    NonFinite { key_path: String, value: f64 },
    Custom(String),
}

impl std::fmt::Display for ProbeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProbeError::NonFinite { key_path, value } => write!(f, "{key_path} is {value}"),
            ProbeError::Custom(m) => f.write_str(m),
        }
    }
}
impl std::error::Error for ProbeError {}
impl serde::ser::Error for ProbeError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        ProbeError::Custom(msg.to_string())
    }
}

enum Seg {
    Key(String),
    Index(usize),
}

#[derive(Default)]
struct Probe {
    path: Vec<Seg>,
}

impl Probe {
    fn path_string(&self) -> String {
        if self.path.is_empty() {
            return ".".to_string();
        }
        let mut s = String::new();
        for seg in &self.path {
            match seg {
                Seg::Key(k) => {
                    s.push('.');
                    s.push_str(k);
                }
                Seg::Index(i) => s.push_str(&format!("[{i}]")),
            }
        }
        s
    }
    fn float(&self, v: f64) -> Result<(), ProbeError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(ProbeError::NonFinite {
                key_path: self.path_string(),
                value: v,
            })
        }
    }
    fn nested<T: Serialize + ?Sized>(&mut self, seg: Seg, v: &T) -> Result<(), ProbeError> {
        self.path.push(seg);
        let r = v.serialize(&mut *self);
        self.path.pop();
        r
    }
}

fn check_finite<T: Serialize + ?Sized>(value: &T) -> Result<(), ProbeError> {
    value.serialize(&mut Probe::default())
}

struct Compound<'a> {
    probe: &'a mut Probe,
    index: usize,
    key: Option<String>,
    pushed: bool,
}

impl<'a> Compound<'a> {
    fn new(probe: &'a mut Probe, variant: Option<&'static str>) -> Self {
        let pushed = variant.is_some();
        if let Some(v) = variant {
            probe.path.push(Seg::Key(v.to_string()));
        }
        Compound {
            probe,
            index: 0,
            key: None,
            pushed,
        }
    }
    fn element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), ProbeError> {
        let i = self.index;
        self.index += 1;
        self.probe.nested(Seg::Index(i), v)
    }
    fn end(self) -> Result<(), ProbeError> {
        if self.pushed {
            self.probe.path.pop();
        }
        Ok(())
    }
}

fn key_string<T: Serialize + ?Sized>(key: &T) -> String {
    match serde_json::to_value(key) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(v) => v.to_string(),
        Err(_) => "<key>".to_string(),
    }
}

macro_rules! ok_scalars {
    ($($name:ident : $t:ty),*) => {
        $(fn $name(self, _v: $t) -> Result<(), ProbeError> { Ok(()) })*
    };
}

impl<'a> serde::Serializer for &'a mut Probe {
    type Ok = ();
    type Error = ProbeError;
    type SerializeSeq = Compound<'a>;
    type SerializeTuple = Compound<'a>;
    type SerializeTupleStruct = Compound<'a>;
    type SerializeTupleVariant = Compound<'a>;
    type SerializeMap = Compound<'a>;
    type SerializeStruct = Compound<'a>;
    type SerializeStructVariant = Compound<'a>;

    ok_scalars!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_i128: i128, serialize_u8: u8, serialize_u16: u16,
        serialize_u32: u32, serialize_u64: u64, serialize_u128: u128, serialize_char: char,
        serialize_str: &str, serialize_bytes: &[u8]);

    fn serialize_f32(self, v: f32) -> Result<(), ProbeError> {
        self.float(f64::from(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), ProbeError> {
        self.float(v)
    }
    fn serialize_none(self) -> Result<(), ProbeError> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), ProbeError> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), ProbeError> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), ProbeError> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<(), ProbeError> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), ProbeError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), ProbeError> {
        self.nested(Seg::Key(variant.to_string()), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Compound<'a>, ProbeError> {
        Ok(Compound::new(self, None))
    }
    fn serialize_tuple(self, _: usize) -> Result<Compound<'a>, ProbeError> {
        Ok(Compound::new(self, None))
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Compound<'a>, ProbeError> {
        Ok(Compound::new(self, None))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'a>, ProbeError> {
        Ok(Compound::new(self, Some(variant)))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Compound<'a>, ProbeError> {
        Ok(Compound::new(self, None))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Compound<'a>, ProbeError> {
        Ok(Compound::new(self, None))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'a>, ProbeError> {
        Ok(Compound::new(self, Some(variant)))
    }
}

macro_rules! seq_like {
    ($tr:ident, $method:ident) => {
        impl serde::ser::$tr for Compound<'_> {
            type Ok = ();
            type Error = ProbeError;
            fn $method<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), ProbeError> {
                self.element(v)
            }
            fn end(self) -> Result<(), ProbeError> {
                Compound::end(self)
            }
        }
    };
}
seq_like!(SerializeSeq, serialize_element);
seq_like!(SerializeTuple, serialize_element);
seq_like!(SerializeTupleStruct, serialize_field);
seq_like!(SerializeTupleVariant, serialize_field);

macro_rules! struct_like {
    ($tr:ident) => {
        impl serde::ser::$tr for Compound<'_> {
            type Ok = ();
            type Error = ProbeError;
            fn serialize_field<T: Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                v: &T,
            ) -> Result<(), ProbeError> {
                self.probe.nested(Seg::Key(key.to_string()), v)
            }
            fn end(self) -> Result<(), ProbeError> {
                Compound::end(self)
            }
        }
    };
}
struct_like!(SerializeStruct);
struct_like!(SerializeStructVariant);

impl serde::ser::SerializeMap for Compound<'_> {
    type Ok = ();
    type Error = ProbeError;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), ProbeError> {
        self.key = Some(key_string(key));
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), ProbeError> {
        let key = self.key.take().unwrap_or_default();
        self.probe.nested(Seg::Key(key), v)
    }
    fn end(self) -> Result<(), ProbeError> {
        Compound::end(self)
    }
}
