//! The column builder every table of the archive is made with.

use std::sync::Arc;

use arrow::array::{
    ArrayRef, BooleanArray, FixedSizeListArray, Float64Array, Int32Array, ListArray, StringArray,
    UInt32Array, UInt64Array,
};
use arrow::buffer::OffsetBuffer;
use arrow::datatypes::{DataType, Field};

use super::ArchiveError;

/// Column builders, one `Vec` per column, turned into arrays at the end.
#[derive(Default)]
pub(super) struct Table {
    columns: Vec<(String, ArrayRef)>,
}

impl Table {
    pub(super) fn col(&mut self, name: &str, a: ArrayRef) {
        self.columns.push((name.to_string(), a));
    }
    pub(super) fn f64(&mut self, name: &str, v: Vec<f64>) {
        self.col(name, Arc::new(Float64Array::from(v)));
    }
    pub(super) fn opt_f64(&mut self, name: &str, v: Vec<Option<f64>>) {
        self.col(name, Arc::new(Float64Array::from(v)));
    }
    pub(super) fn u64(&mut self, name: &str, v: Vec<u64>) {
        self.col(name, Arc::new(UInt64Array::from(v)));
    }
    pub(super) fn opt_u64(&mut self, name: &str, v: Vec<Option<u64>>) {
        self.col(name, Arc::new(UInt64Array::from(v)));
    }
    pub(super) fn u32(&mut self, name: &str, v: Vec<u32>) {
        self.col(name, Arc::new(UInt32Array::from(v)));
    }
    pub(super) fn i32(&mut self, name: &str, v: Vec<i32>) {
        self.col(name, Arc::new(Int32Array::from(v)));
    }
    pub(super) fn str(&mut self, name: &str, v: Vec<String>) {
        self.col(name, Arc::new(StringArray::from(v)));
    }
    pub(super) fn bool(&mut self, name: &str, v: Vec<bool>) {
        self.col(name, Arc::new(BooleanArray::from(v)));
    }
    /// Fixed-size lists of `size` doubles per row from a flat vector.
    pub(super) fn fixed(
        &mut self,
        table: &'static str,
        name: &str,
        flat: Vec<f64>,
        size: i32,
    ) -> Result<(), ArchiveError> {
        let item = Arc::new(Field::new("item", DataType::Float64, false));
        let a = FixedSizeListArray::try_new(item, size, Arc::new(Float64Array::from(flat)), None)
            .map_err(|source| ArchiveError::Arrow { table, source })?;
        self.col(name, Arc::new(a));
        Ok(())
    }
    /// Per row a list of `d`-vectors (positions) from per-row flat vectors.
    pub(super) fn vectors(
        &mut self,
        table: &'static str,
        name: &str,
        rows: Vec<Vec<f64>>,
        d: i32,
    ) -> Result<(), ArchiveError> {
        let lengths: Vec<usize> = rows.iter().map(|r| r.len() / d as usize).collect();
        let flat: Vec<f64> = rows.into_iter().flatten().collect();
        let item = Arc::new(Field::new("item", DataType::Float64, false));
        let inner =
            FixedSizeListArray::try_new(item.clone(), d, Arc::new(Float64Array::from(flat)), None)
                .map_err(|source| ArchiveError::Arrow { table, source })?;
        let inner_field = Arc::new(Field::new("item", DataType::FixedSizeList(item, d), false));
        let list = ListArray::try_new(
            inner_field,
            OffsetBuffer::from_lengths(lengths),
            Arc::new(inner),
            None,
        )
        .map_err(|source| ArchiveError::Arrow { table, source })?;
        self.col(name, Arc::new(list));
        Ok(())
    }

    /// The number of rows (0 for a table without columns).
    pub(super) fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.1.len())
    }

    /// The named columns, in the order they were added.
    pub(super) fn into_columns(self) -> Vec<(String, ArrayRef)> {
        self.columns
    }
}
