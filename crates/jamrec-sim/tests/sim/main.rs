//! jamrec-sim's integration tests, one binary with a module per topic.

mod space;
