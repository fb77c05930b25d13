//! The mesh, as the launcher runs it: start and watch it (`run`), supervise
//! its processes (`supervise`, `children`), record what the plant did
//! (`record`; the controllers' own statuses, `status`), tell the user (`console`), and `neuromesh ctl`, the client of a
//! running mesh (`ctl`).

mod children;
mod console;
pub mod ctl;
pub mod record;
pub mod run;
mod status;
mod stream;
mod supervise;
