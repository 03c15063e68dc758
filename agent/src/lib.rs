//! The agent of one robot. [`controller`] is the pure per-step computation (no IPC);
//! [`transport`] connects it to the world over iceoryx2.

pub mod controller;
pub mod reading;
pub mod transport;

pub use controller::{Controller, Output};
