//! The [`Sink`] trait and the sinks that need no file: [`FanOut`],
//! [`MemorySink`], [`NullSink`].

use super::{Message, RecordError};

/// A destination for the messages of a run.
///
/// The protocol calls [`emit`](Sink::emit) for every message in order,
/// [`flush`](Sink::flush) at every accepted packing state, and
/// [`finish`](Sink::finish) once when the run ends cleanly (after the
/// `/run/end` message). A run that fails or is interrupted never calls
/// `finish`; what was flushed must still be there.
pub trait Sink {
    /// Records one message.
    ///
    /// # Errors
    /// Any failure to record it; the run stops on the first one.
    fn emit(&mut self, msg: &Message) -> Result<(), RecordError>;

    /// Makes everything emitted so far durable: after `flush` returns, a
    /// durable sink must keep those messages through a crash of the process
    /// (or of the machine, as far as the OS allows). Called at every accepted
    /// state. The default does nothing.
    ///
    /// # Errors
    /// Any failure to write or sync.
    fn flush(&mut self) -> Result<(), RecordError> {
        Ok(())
    }

    /// Completes the recording after a clean end (e.g. writes indices, moves
    /// the file into place). Called once; the default does nothing.
    ///
    /// # Errors
    /// Any failure to complete the recording.
    fn finish(&mut self) -> Result<(), RecordError> {
        Ok(())
    }
}

impl<T: Sink + ?Sized> Sink for &mut T {
    fn emit(&mut self, msg: &Message) -> Result<(), RecordError> {
        (**self).emit(msg)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        (**self).flush()
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        (**self).finish()
    }
}

impl<T: Sink + ?Sized> Sink for Box<T> {
    fn emit(&mut self, msg: &Message) -> Result<(), RecordError> {
        (**self).emit(msg)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        (**self).flush()
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        (**self).finish()
    }
}

/// Feeds every message to several sinks, in the order they were added.
///
/// [`emit`](Sink::emit) and [`flush`](Sink::flush) stop at the first sink
/// that fails and return its error (later sinks do not see that call).
/// [`finish`](Sink::finish) finishes every sink even if one fails, so the
/// others still complete their recordings, and returns the first error.
#[derive(Default)]
pub struct FanOut {
    sinks: Vec<Box<dyn Sink>>,
}

impl FanOut {
    /// A fan-out with no sinks (it accepts and drops everything).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `sink` after the existing ones.
    pub fn push(&mut self, sink: impl Sink + 'static) {
        self.sinks.push(Box::new(sink));
    }

    /// Builder form of [`push`](Self::push).
    #[must_use]
    pub fn with(mut self, sink: impl Sink + 'static) -> Self {
        self.push(sink);
        self
    }

    /// Number of sinks.
    #[must_use]
    pub fn len(&self) -> usize {
        self.sinks.len()
    }

    /// `true` when there are no sinks.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.sinks.is_empty()
    }
}

impl Sink for FanOut {
    fn emit(&mut self, msg: &Message) -> Result<(), RecordError> {
        self.sinks.iter_mut().try_for_each(|s| s.emit(msg))
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.sinks.iter_mut().try_for_each(Sink::flush)
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        let mut first = Ok(());
        for sink in &mut self.sinks {
            let result = sink.finish();
            if first.is_ok() {
                first = result;
            }
        }
        first
    }
}

/// Keeps every message in memory, and counts flushes and finishes (tests use
/// the counts to check the sink contract).
#[derive(Clone, Debug, Default)]
pub struct MemorySink {
    messages: Vec<Message>,
    flushes: usize,
    finishes: usize,
}

impl MemorySink {
    /// An empty sink.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The messages emitted so far, in order.
    #[must_use]
    pub fn messages(&self) -> &[Message] {
        &self.messages
    }

    /// The messages emitted, in order.
    #[must_use]
    pub fn into_messages(self) -> Vec<Message> {
        self.messages
    }

    /// How many times [`Sink::flush`] was called.
    #[must_use]
    pub fn flushes(&self) -> usize {
        self.flushes
    }

    /// How many times [`Sink::finish`] was called.
    #[must_use]
    pub fn finishes(&self) -> usize {
        self.finishes
    }
}

impl Sink for MemorySink {
    fn emit(&mut self, msg: &Message) -> Result<(), RecordError> {
        self.messages.push(msg.clone());
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.flushes += 1;
        Ok(())
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        self.finishes += 1;
        Ok(())
    }
}

/// Accepts and drops every message.
#[derive(Clone, Copy, Debug, Default)]
pub struct NullSink;

impl Sink for NullSink {
    fn emit(&mut self, _msg: &Message) -> Result<(), RecordError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::samples;
    use super::*;
    use std::cell::RefCell;
    use std::rc::Rc;

    /// Shares a [`MemorySink`] so the test can look at it after handing it over.
    #[derive(Clone, Default)]
    struct Shared(Rc<RefCell<MemorySink>>);

    impl Sink for Shared {
        fn emit(&mut self, msg: &Message) -> Result<(), RecordError> {
            self.0.borrow_mut().emit(msg)
        }
        fn flush(&mut self) -> Result<(), RecordError> {
            self.0.borrow_mut().flush()
        }
        fn finish(&mut self) -> Result<(), RecordError> {
            self.0.borrow_mut().finish()
        }
    }

    /// Fails every call.
    struct Failing;

    impl Sink for Failing {
        fn emit(&mut self, _msg: &Message) -> Result<(), RecordError> {
            Err(RecordError::UnknownTopic {
                topic: "failing".into(),
            })
        }
        fn finish(&mut self) -> Result<(), RecordError> {
            Err(RecordError::UnknownTopic {
                topic: "failing".into(),
            })
        }
    }

    #[test]
    fn fan_out_delivers_to_every_sink_in_order() {
        let (a, b) = (Shared::default(), Shared::default());
        let mut fan = FanOut::new().with(a.clone()).with(b.clone()).with(NullSink);
        assert_eq!(fan.len(), 3);
        let all = samples::all();
        for m in &all {
            fan.emit(m).expect("emits");
        }
        fan.flush().expect("flushes");
        fan.flush().expect("flushes");
        fan.finish().expect("finishes");
        for s in [a, b] {
            let s = s.0.borrow();
            assert_eq!(s.messages(), all.as_slice());
            assert_eq!((s.flushes(), s.finishes()), (2, 1));
        }
    }

    #[test]
    fn fan_out_stops_emit_at_the_first_error_but_finishes_every_sink() {
        let (before, after) = (Shared::default(), Shared::default());
        let mut fan = FanOut::new()
            .with(before.clone())
            .with(Failing)
            .with(after.clone());
        let msg = &samples::all()[0];
        assert!(
            matches!(fan.emit(msg), Err(RecordError::UnknownTopic { topic }) if topic == "failing")
        );
        assert_eq!(before.0.borrow().messages().len(), 1);
        assert!(after.0.borrow().messages().is_empty());
        assert!(fan.finish().is_err());
        assert_eq!(
            (before.0.borrow().finishes(), after.0.borrow().finishes()),
            (1, 1)
        );
    }

    #[test]
    fn memory_sink_through_references_and_boxes() {
        let mut memory = MemorySink::new();
        let all = samples::all();
        {
            let by_ref: &mut MemorySink = &mut memory;
            by_ref.emit(&all[0]).expect("emits");
            let mut boxed: Box<dyn Sink + '_> = Box::new(&mut memory);
            boxed.emit(&all[1]).expect("emits");
            boxed.flush().expect("flushes");
        }
        assert_eq!(memory.flushes(), 1);
        assert_eq!(memory.into_messages(), all[..2].to_vec());
        assert!(FanOut::new().is_empty());
        assert!(NullSink.emit(&all[2]).is_ok() && NullSink.flush().is_ok());
    }
}
