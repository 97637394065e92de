//! The end-to-end jobs that tie the stages together: a run (simulated or recorded)
//! → poses refined when asked → stops to fuse → global maps on a backend → outputs and metrics.

pub mod backend;
pub mod extent;
pub mod map_job;
pub mod refinement;
pub mod stop_selection;

pub use backend::{Backend, BackendChoice};
pub use extent::{MapExtent, MapGrid, StopsOutside};
pub use map_job::{MapJob, MapOptions};
pub use refinement::{PathError, Refinement};
pub use stop_selection::{PoseSource, RepeatPolicy, RepeatRule, SaturationPolicy, StopPolicy};
