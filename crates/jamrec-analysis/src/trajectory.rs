//! One trajectory as the analyses see it: rebuilt from its messages alone.

use super::AnalysisError;
use crate::msg;
use crate::record::Message;

/// An accepted ladder state with its moduli.
#[derive(Clone, Debug, PartialEq)]
pub struct StatePoint {
    /// Ladder index.
    pub index: u64,
    /// Target pressure.
    pub target: f64,
    /// Measured pressure.
    pub pressure: f64,
    /// Packing fraction.
    pub phi: f64,
    /// `N_c`.
    pub n_contacts: u32,
    /// `N_c - N_c^0`.
    pub excess_contacts: i32,
    /// Number of rattlers.
    pub n_rattlers: usize,
    /// Backbone network, sorted pairs.
    pub network: Vec<(u32, u32)>,
    /// `G`, `G_a`, `G_n`, `B`.
    pub g: f64,
    /// Affine part.
    pub g_affine: f64,
    /// Non-affine part.
    pub g_nonaffine: f64,
    /// Bulk modulus.
    pub bulk: f64,
    /// P jumped over this target's window.
    pub window_missed: bool,
}

/// A trajectory: its header, accepted states in order and its contact changes.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// The run header.
    pub header: msg::RunHeader,
    /// Accepted ladder states, in ladder order.
    pub states: Vec<StatePoint>,
    /// Bracketed contact changes, in order.
    pub changes: Vec<msg::ContactChange>,
    /// Whether the recording ends with a run end (a complete run).
    pub complete: bool,
}

impl Trajectory {
    /// Rebuilds a trajectory from its messages (a complete or a partial
    /// recording: states without their moduli message are dropped).
    pub fn from_messages(messages: &[Message]) -> Result<Self, AnalysisError> {
        let header = messages
            .iter()
            .find_map(|m| {
                if let Message::Header(h) = m {
                    Some(h.clone())
                } else {
                    None
                }
            })
            .ok_or(AnalysisError::NoHeader)?;
        let mut states: Vec<StatePoint> = Vec::new();
        let mut pending: Option<StatePoint> = None;
        let mut changes = Vec::new();
        let mut complete = false;
        for m in messages {
            match m {
                Message::State(s) if s.phase == msg::Phase::Ladder as i32 => {
                    pending = Some(StatePoint {
                        index: s.state_index,
                        target: s.pressure_target,
                        pressure: s.pressure,
                        phi: s.phi,
                        n_contacts: s.n_contacts,
                        excess_contacts: s.excess_contacts,
                        n_rattlers: s.rattlers.len(),
                        network: s
                            .contact_i
                            .iter()
                            .copied()
                            .zip(s.contact_j.iter().copied())
                            .collect(),
                        g: f64::NAN,
                        g_affine: f64::NAN,
                        g_nonaffine: f64::NAN,
                        bulk: f64::NAN,
                        window_missed: s.window_missed,
                    });
                }
                Message::Moduli(md) if md.phase == msg::Phase::Ladder as i32 => {
                    if let Some(mut s) = pending.take().filter(|s| s.index == md.state_index) {
                        s.g = md.g;
                        s.g_affine = md.g_affine;
                        s.g_nonaffine = md.g_nonaffine;
                        s.bulk = md.bulk;
                        states.push(s);
                    }
                }
                Message::Change(c) => changes.push(c.clone()),
                Message::End(_) => complete = true,
                _ => {}
            }
        }
        // A change is usable only when both of its ladder states are.
        let last = states.last().map_or(0, |s| s.index);
        changes.retain(|c| c.to_state_index <= last);
        Ok(Self {
            header,
            states,
            changes,
            complete,
        })
    }

    /// Exponent alpha of the potential.
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.header.alpha
    }
}
