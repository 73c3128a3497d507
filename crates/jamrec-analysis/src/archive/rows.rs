//! What the archive keeps of one recording's messages, so the messages can
//! be dropped as soon as the recording is analysed: its compression steps
//! and its ladder states and moduli, without the per-particle fields no
//! table holds (contact lists and diameters of the states; the displacement fields
//! and the contact changes' end states are left out altogether).

use crate::msg;
use crate::record::Message;

/// The per-message rows of one recording (see the module docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordingRows {
    /// Every compression step, in order.
    pub steps: Vec<msg::CompressionStep>,
    /// The ladder's packing states, in order, without contact lists and
    /// diameters.
    pub states: Vec<msg::PackingState>,
    /// The ladder's moduli, in order.
    pub moduli: Vec<msg::Moduli>,
}

impl RecordingRows {
    /// The rows of `messages`.
    #[must_use]
    pub fn of(messages: &[Message]) -> Self {
        let ladder = msg::Phase::Ladder as i32;
        let mut rows = Self::default();
        for m in messages {
            match m {
                Message::Step(s) => rows.steps.push(*s),
                Message::State(s) if s.phase == ladder => rows.states.push(msg::PackingState {
                    contact_i: Vec::new(),
                    contact_j: Vec::new(),
                    diameters: Vec::new(),
                    ..s.clone()
                }),
                Message::Moduli(s) if s.phase == ladder => rows.moduli.push(s.clone()),
                _ => {}
            }
        }
        rows
    }
}
