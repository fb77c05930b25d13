//! Offline tools, no mesh: a launch file run in one process (`sim`), a run's
//! figures as PNGs (`plot`), the benchmarks (`bench`, forwarded to `nm-bench`).

pub mod bench;
pub mod plot;
pub mod sim;
