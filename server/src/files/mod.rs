//! Plain-text file formats read and written by the console.

pub mod csv;
