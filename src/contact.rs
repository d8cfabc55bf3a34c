//! contact (to be written).
