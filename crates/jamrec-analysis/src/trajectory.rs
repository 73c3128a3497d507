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
    /// The lowest non-trivial eigenvalue of the backbone Hessian
    /// (`PackingState::lambda_min`, format 1.1; NaN where it was not
    /// computed, recorded as 0). It goes to zero at a fold, like
    /// `sqrt(phi* - phi)` (PHYSICS.md 9): the fit's fold rule reads it
    /// ([`crate::FOLD_LAMBDA_FRACTION`]).
    pub lambda_min: f64,
    /// P jumped over this target's window.
    pub window_missed: bool,
}

impl StatePoint {
    /// A recorded state with its moduli (NaN moduli without them).
    #[must_use]
    pub fn of(s: &msg::PackingState, moduli: Option<&msg::Moduli>) -> Self {
        let mut p = Self {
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
            lambda_min: if s.lambda_min > 0.0 {
                s.lambda_min
            } else {
                f64::NAN
            },
            window_missed: s.window_missed,
        };
        if let Some(m) = moduli {
            p.set_moduli(m);
        }
        p
    }

    /// The recorded moduli, unless they come from the dense pseudo-inverse
    /// ([`usable_moduli`]): then `G` and `B` are unavailable (NaN).
    fn set_moduli(&mut self, m: &msg::Moduli) {
        if usable_moduli(m) {
            self.g = m.g;
            self.g_affine = m.g_affine;
            self.g_nonaffine = m.g_nonaffine;
            self.bulk = m.bulk;
        }
    }

    /// Jammed: `P > 0` and a backbone (a state of no family otherwise:
    /// after a collapse, before the re-jamming).
    #[must_use]
    pub fn is_jammed(&self) -> bool {
        self.pressure > 0.0 && !self.network.is_empty()
    }
}

/// Which end of a bracketed change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum End {
    /// The last state of the lower network (`ContactChange::lower`).
    Lower,
    /// The first state of the upper network (`ContactChange::upper`).
    Upper,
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
    /// States sampled inside the families (phase FAMILY, `jamrec run
    /// --family-samples`), with their moduli, in recorded order.
    pub samples: Vec<StatePoint>,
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
        let mut samples: Vec<StatePoint> = Vec::new();
        let mut sample: Option<StatePoint> = None;
        let mut complete = false;
        for m in messages {
            match m {
                Message::State(s) if s.phase == msg::Phase::Ladder as i32 => {
                    pending = Some(StatePoint::of(s, None));
                }
                Message::Moduli(md) if md.phase == msg::Phase::Ladder as i32 => {
                    if let Some(mut s) = pending.take().filter(|s| s.index == md.state_index) {
                        s.set_moduli(md);
                        states.push(s);
                    }
                }
                Message::State(s) if s.phase == msg::Phase::Family as i32 => {
                    sample = Some(StatePoint::of(s, None));
                }
                Message::Moduli(md) if md.phase == msg::Phase::Family as i32 => {
                    if let Some(mut s) = sample.take() {
                        s.set_moduli(md);
                        samples.push(s);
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
            samples,
            complete,
        })
    }

    /// The recorded end state `end` of change `k` (an index into
    /// [`Self::changes`]) with its recorded moduli (NaN moduli when the
    /// change has none); `None` when the change lacks that state. Its
    /// `index` and `target` are the end's own recorded `state_index` and
    /// `pressure_target`.
    #[must_use]
    pub fn change_end(&self, k: usize, end: End) -> Option<StatePoint> {
        let c = self.changes.get(k)?;
        let (s, m) = match end {
            End::Lower => (c.lower.as_ref()?, c.lower_moduli.as_ref()),
            End::Upper => (c.upper.as_ref()?, c.upper_moduli.as_ref()),
        };
        Some(StatePoint::of(s, m))
    }

    /// Exponent alpha of the potential.
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.header.alpha
    }
}

/// Whether a state's recorded moduli can be used: solved by Cholesky (the
/// pinned Hessian positive definite: a stable state), or nothing to solve (no
/// backbone). Sparse LU and the dense eigen pseudo-inverse are the
/// protocol's fallbacks when Cholesky fails, i.e. when the state is a saddle
/// or marginal: past a fold on its family's unstable branch, or at it
/// (`lambda_min` 0). There `G` and `B` diverge, with either sign (2D N = 64
/// alpha 5/2: seed 11 change 65's lower end, LU, `G = +2.1e4`, `B = +5.8e3`;
/// seed 2 change 55's, pseudo-inverse, `G = +2.5e4`), and a pseudo-inverse
/// that drops soft modes is no modulus at all: the replay leaves those moduli
/// out of `DeltaG`, fits and means (issue 18 item 5).
#[must_use]
pub fn usable_moduli(m: &msg::Moduli) -> bool {
    m.solver != msg::Solver::DenseEigen as i32 && m.solver != msg::Solver::SparseLu as i32
}
