//! Printing that never panics. `println!` and `eprintln!` panic when their stream cannot
//! be written: a stderr redirected to a file on a full disk (the run directory's
//! `logs/*.stderr`), a stdout piped into `head` that has exited. Every binary prints
//! through these (`clippy.toml` disallows the std macros):
//!
//! - [`errln!`] and [`err!`] (stderr, diagnostics): a line that cannot be written is lost
//!   and the process goes on, to exit with its own status rather than 101;
//! - [`outln!`] and [`out!`] (stdout, often the product: a scenario, a table row) give the
//!   write's `io::Result`, for the caller to fail on (the machine's fault, exit 4) or to
//!   ignore where stdout only repeats a file.

/// `println!` that gives the write's `std::io::Result<()>` instead of panicking.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        ::std::writeln!(::std::io::stdout(), $($arg)*)
    }};
}

/// `print!` that gives the write's `std::io::Result<()>` instead of panicking.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        ::std::write!(::std::io::stdout(), $($arg)*)
    }};
}

/// `eprintln!` that loses the line instead of panicking when stderr cannot be written.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stderr(), $($arg)*);
    }};
}

/// `eprint!` that loses the text instead of panicking when stderr cannot be written.
#[macro_export]
macro_rules! err {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::write!(::std::io::stderr(), $($arg)*);
    }};
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_form_expands() {
        crate::outln!().unwrap();
        crate::outln!("{} {x}", 1, x = 2).unwrap();
        crate::out!("").unwrap();
        crate::errln!();
        crate::errln!("{}", "a line");
        crate::err!("{}", "");
    }
}
