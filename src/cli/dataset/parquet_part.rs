//! One dataset part as a Parquet file: one row per sample, labels as plain columns, signals
//! as `list<double>` columns (the 3-level LIST layout pyarrow, pandas and Spark read), one row
//! group, Snappy pages. Written under a hidden name beside its final one and renamed when
//! complete, so that a part either exists whole or not at all.

use anyhow::{Context, Result};
use parquet::basic::{Compression, LogicalType, Repetition, Type as Physical};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use std::path::Path;
use std::sync::Arc;

/// The values of one column, a row per sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    Int(Vec<i64>),
    Float(Vec<f64>),
    Text(Vec<String>),
    /// Every row's values concatenated, and each row's length.
    FloatList {
        values: Vec<f64>,
        lengths: Vec<usize>,
    },
}

impl Column {
    fn schema(&self, name: &str) -> Result<Type> {
        fn primitive(
            name: &str,
            physical: Physical,
        ) -> parquet::schema::types::PrimitiveTypeBuilder<'_> {
            Type::primitive_type_builder(name, physical).with_repetition(Repetition::REQUIRED)
        }
        Ok(match self {
            Column::Int(_) => primitive(name, Physical::INT64).build()?,
            Column::Float(_) => primitive(name, Physical::DOUBLE).build()?,
            Column::Text(_) => primitive(name, Physical::BYTE_ARRAY)
                .with_logical_type(Some(LogicalType::String))
                .build()?,
            Column::FloatList { .. } => {
                let element = primitive("element", Physical::DOUBLE).build()?;
                let list = Type::group_type_builder("list")
                    .with_repetition(Repetition::REPEATED)
                    .with_fields(vec![Arc::new(element)])
                    .build()?;
                Type::group_type_builder(name)
                    .with_repetition(Repetition::REQUIRED)
                    .with_logical_type(Some(LogicalType::List))
                    .with_fields(vec![Arc::new(list)])
                    .build()?
            }
        })
    }
}

/// Writes `columns` (equal row counts) as the Parquet file `path`.
pub fn write(path: &Path, columns: &[(String, Column)]) -> Result<()> {
    let mut names: Vec<&str> = columns.iter().map(|(n, _)| n.as_str()).collect();
    names.sort_unstable();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        anyhow::bail!("{}: two columns named {}", path.display(), w[0]);
    }
    let fields = columns
        .iter()
        .map(|(name, c)| c.schema(name).map(Arc::new))
        .collect::<Result<Vec<_>>>()?;
    let schema = Arc::new(
        Type::group_type_builder("schema")
            .with_fields(fields)
            .build()?,
    );
    let properties = Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_dictionary_enabled(false)
            .set_created_by(format!("wheelrail {}", env!("CARGO_PKG_VERSION")))
            .build(),
    );
    // Hidden while incomplete: readers of the directory (pyarrow, pandas, Spark, Dask) skip
    // names starting with `.` or `_`.
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let partial = path.with_file_name(format!(".{name}.partial"));
    let file = std::fs::File::create(&partial)
        .with_context(|| format!("creating {}", partial.display()))?;
    let mut writer = SerializedFileWriter::new(file, schema, properties)?;
    let mut group = writer.next_row_group()?;
    for (_, column) in columns {
        let mut out = group.next_column()?.expect("one writer per schema column");
        match column {
            Column::Int(v) => {
                out.typed::<Int64Type>().write_batch(v, None, None)?;
            }
            Column::Float(v) => {
                out.typed::<DoubleType>().write_batch(v, None, None)?;
            }
            Column::Text(v) => {
                let bytes: Vec<ByteArray> = v
                    .iter()
                    .map(|s| ByteArray::from(s.as_bytes().to_vec()))
                    .collect();
                out.typed::<ByteArrayType>()
                    .write_batch(&bytes, None, None)?;
            }
            Column::FloatList { values, lengths } => {
                // Definition level 1: an element; 0: an empty row. Repetition level 0 starts
                // a row.
                let mut definition = Vec::with_capacity(values.len());
                let mut repetition = Vec::with_capacity(values.len());
                for &n in lengths {
                    definition.extend((0..n.max(1)).map(|_| i16::from(n > 0)));
                    repetition.extend((0..n.max(1)).map(|k| i16::from(k > 0)));
                }
                out.typed::<DoubleType>().write_batch(
                    values,
                    Some(&definition),
                    Some(&repetition),
                )?;
            }
        }
        out.close()?;
    }
    group.close()?;
    writer.close()?;
    std::fs::rename(&partial, path)
        .with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
    Ok(())
}
