//! How the three binaries (`formica-host`, `firmware-sim`, `formica-demo`) end: help and
//! version as clap prints them; every error as one line `Error: …` on stderr naming the
//! option or file (clap's usage errors exit 2, every other error 1). A closed standard output
//! (`formica-host … | head -1`) ends the program quietly with status 141, as a Unix tool
//! stopped by SIGPIPE, instead of a panic in `println!`.

use std::process::ExitCode;

/// clap's error as one line, without its `error:` prefix, usage and `--help` hint.
pub fn clap_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let body = ["\n\nUsage:", "\nUsage:", "\n\nFor more information"]
        .iter()
        .filter_map(|m| text.find(m))
        .min()
        .map_or(text.as_str(), |i| &text[..i]);
    let line = one_line(body);
    line.strip_prefix("error: ").unwrap_or(&line).to_string()
}

/// `text` with its lines trimmed and joined by single spaces.
pub fn one_line(text: &str) -> String {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Whether a panic message is `println!`'s on a closed standard output.
pub fn is_broken_pipe(message: &str) -> bool {
    message.contains("failed printing to stdout") && message.contains("Broken pipe")
}

/// Exit status of a program whose standard output was closed (128 + SIGPIPE).
pub const BROKEN_PIPE_STATUS: i32 = 141;

/// Parses the command line as `C` and runs it: the `main` of each binary.
pub fn main_with<C: clap::Parser>(run: impl FnOnce(C) -> anyhow::Result<()>) -> ExitCode {
    use clap::error::ErrorKind;
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if is_broken_pipe(message) {
            std::process::exit(BROKEN_PIPE_STATUS);
        }
        report(info);
    }));
    let cli = match C::try_parse() {
        Ok(c) => c,
        Err(e) => {
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
            }
            eprintln!("Error: {}", clap_line(&e));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {}", one_line(&format!("{e:#}")));
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct T {
        #[arg(long)]
        width: f32,
    }

    #[test]
    fn only_a_closed_stdout_is_a_broken_pipe() {
        assert!(is_broken_pipe(
            "failed printing to stdout: Broken pipe (os error 32)"
        ));
        assert!(!is_broken_pipe("index out of bounds"));
        assert!(!is_broken_pipe("failed printing to stdout: No space left"));
    }

    #[test]
    fn clap_errors_become_one_line() {
        let e = T::try_parse_from(["t", "--width", "x"]).unwrap_err();
        let l = clap_line(&e);
        assert!(
            l.starts_with("invalid value 'x' for '--width <WIDTH>'"),
            "{l}"
        );
        assert!(!l.contains('\n'));
        let e = T::try_parse_from(["t"]).unwrap_err();
        let l = clap_line(&e);
        assert!(l.contains("--width"), "{l}");
        assert!(!l.contains("Usage"), "{l}");
    }
}
