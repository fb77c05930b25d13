//! Offline tools, no mesh: a launch file run in one process (`sim`), every
//! scheme under every condition in one process (`compare`), a run's figures
//! as PNGs (`plot`), a launch file for a new robot (`init`), the benchmarks (`bench`, forwarded to `nm-bench`).

pub mod bench;
pub mod compare;
pub mod init;
pub mod plot;
pub mod sim;
