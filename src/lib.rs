pub use mote_core::*;
