//! What both binaries share at the command-line edge: the exit codes, the
//! one failure type that carries one ([`Failure`]), clap's usage errors as
//! one line (the project's error convention) with exit code 2, and writing
//! to stdout.

use std::process::ExitCode;

/// The exit codes of both binaries (README, *Exit codes*); 0 is success.
pub mod exit {
    /// The command failed: a run (its recording is kept, ending in
    /// `/run/end`), an analysis, or writing an output.
    pub const FAILED: u8 = 1;
    /// Bad input: an invalid flag or value, a malformed config, packing or
    /// study file, an unusable recording, an existing output without
    /// `--force`; nothing is written.
    pub const BAD_INPUT: u8 = 2;
    /// Damaged recordings: `jamrec inspect` found damage; `jamreplay`
    /// produced its output but used some recordings up to their damage or
    /// skipped them.
    pub const DAMAGED: u8 = 3;
}

/// An error with the exit code it maps to; [`Failure::exit`] reports it
/// (`error: <the error and its causes, on one line>` on stderr) once, at
/// the top of `main`.
#[derive(Debug)]
pub struct Failure {
    code: u8,
    error: anyhow::Error,
}

impl Failure {
    /// Bad input: exit code 2 ([`exit::BAD_INPUT`]).
    pub fn input(error: impl Into<anyhow::Error>) -> Self {
        Self {
            code: exit::BAD_INPUT,
            error: error.into(),
        }
    }

    /// A damaged recording, reported: exit code 3 ([`exit::DAMAGED`]).
    pub fn damaged(error: impl Into<anyhow::Error>) -> Self {
        Self {
            code: exit::DAMAGED,
            error: error.into(),
        }
    }

    /// A failed command: exit code 1 ([`exit::FAILED`]).
    pub fn run(error: impl Into<anyhow::Error>) -> Self {
        Self {
            code: exit::FAILED,
            error: error.into(),
        }
    }

    /// The exit code.
    #[must_use]
    pub fn code(&self) -> u8 {
        self.code
    }

    /// Prints the error and returns its exit code.
    #[must_use]
    pub fn exit(self) -> ExitCode {
        eprintln!("error: {:#}", self.error);
        ExitCode::from(self.code)
    }
}

/// Writes `text` to stdout; a closed pipe (`| head`) is not an error.
pub fn print_out(text: &str) -> Result<(), Failure> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(Failure::run(
            anyhow::Error::new(e).context("cannot write the output"),
        )),
        _ => Ok(()),
    }
}

/// Parses the command line into `T`. `--help` and `--version` print and exit
/// 0; a usage error prints `error: <clap's message up to its usage block, on
/// one line> (see --help)` and exits 2.
pub fn parse_or_exit<T: clap::Parser>() -> Result<T, ExitCode> {
    match T::try_parse() {
        Ok(cli) => Ok(cli),
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            Err(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("error: {} (see --help)", one_line(&e.to_string()));
            Err(ExitCode::from(exit::BAD_INPUT))
        }
    }
}

/// clap's rendered message up to its first blank line, joined on one line,
/// without the leading `error: `.
#[must_use]
pub fn one_line(text: &str) -> String {
    let head: Vec<&str> = text
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect();
    let line = head.join(" ");
    line.strip_prefix("error: ").unwrap_or(&line).to_string()
}

/// Writes the shell completion script of the command-line tool `C`, named
/// `name`, to stdout (`jamrec completions bash`, `jamreplay completions zsh`).
pub fn completions<C: clap::CommandFactory>(
    shell: clap_complete::Shell,
    name: &str,
) -> Result<(), Failure> {
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut C::command(), name, &mut script);
    print_out(&String::from_utf8_lossy(&script))
}

#[cfg(test)]
mod tests {
    #[test]
    fn joins_the_message_before_the_usage_block() {
        let t = "error: the following required arguments were not provided:\n  --resume-from <RUN.mcap>\n\nUsage: jamrec run\n";
        assert_eq!(
            super::one_line(t),
            "the following required arguments were not provided: --resume-from <RUN.mcap>"
        );
    }
}
