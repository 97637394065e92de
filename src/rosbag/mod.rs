//! rosbag2 import (`gridfuse import-bag`, docs/ros.md): MCAP and SQLite bags
//! ([`bag`]), CDR ([`cdr`]) of the messages gridfuse reads ([`messages`]), and the
//! continuous recording turned into a stop-and-sense run log ([`mod@import`]).

pub mod bag;
pub mod cdr;
pub mod import;
pub mod messages;

pub use bag::{read_bag, write_bag, BagFormat, BagMessage};
pub use import::{import, ImportConfig, ImportReport, PoseTopic, StopRule};
