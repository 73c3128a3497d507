//! jamrec's recording format, with nothing of the simulator: the message
//! types generated from `schemas/` ([`msg`]), the sinks every run emits
//! through, the MCAP and JSON Lines writers and the reader that no damaged
//! file can crash ([`record`]), and the scratch directories of the tests
//! ([`scratch`]).

pub mod msg;
pub mod record;
pub mod scratch;
