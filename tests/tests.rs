//! Integration tests: the `pollen` command line as a user runs it (one test binary, one module
//! per job, as ripgrep does).

mod cli;
mod readers;
mod sweep;
