//! A progress bar on stderr fed by the message stream itself (a [`Sink`]), so
//! the protocol knows nothing about terminals. Hidden when stderr is not a
//! terminal or with `--quiet`.

use indicatif::{ProgressBar, ProgressStyle};
use jamrec::record::{Message, RecordError, Sink};

/// Shows accepted targets out of the ladder, the phase and the last pressure.
pub struct ProgressSink {
    bar: ProgressBar,
}

impl ProgressSink {
    /// A bar over `targets` accepted states.
    pub fn new(targets: usize, quiet: bool) -> Self {
        let bar = if quiet {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(targets as u64)
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} states ({eta} left) {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        Self { bar }
    }
}

impl Sink for ProgressSink {
    fn emit(&mut self, msg: &Message) -> Result<(), RecordError> {
        match msg {
            Message::State(s) => {
                self.bar.set_position(u64::from(s.target_index) + 1);
            }
            Message::Step(s) if s.step % 16 == 0 => {
                self.bar
                    .set_message(format!("step {} P = {:.3e}", s.step, s.pressure));
            }
            Message::End(_) => self.bar.finish_and_clear(),
            _ => {}
        }
        Ok(())
    }
}
