//! Writing a demo file ([`DemoWriter`]): the header, then a line per episode marker,
//! step and discard, into a partial file renamed into place when it is finished.

use super::{DEMO_MAGIC, DemoHeader, DemoLine, DemoStep, FLUSH_EVERY_STEPS};
use crate::guard::PartialFile;
use crate::sim::Action;
use std::fmt::Write as _;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Appends a demo file line by line, flushing at least every [`FLUSH_EVERY_STEPS`] steps.
pub struct DemoWriter {
    out: BufWriter<PartialFile>,
    steps_since_flush: u64,
    /// Steps written and not discarded.
    kept_steps: u64,
    current_episode: Option<(u64, u64)>,
    current_episode_steps: u64,
}

impl DemoWriter {
    /// Writes the header to `<path>.partial` ([`PartialFile`]), which [`DemoWriter::finish`]
    /// renames to `path`. Refused when `path` exists and `replace` is false, or another
    /// process writes it. Dropped unfinished (a crash, an error), the partial file keeps
    /// every flushed line.
    pub fn create(path: &Path, header: &DemoHeader, replace: bool) -> std::io::Result<DemoWriter> {
        let mut out = BufWriter::new(PartialFile::create(path, replace)?);
        let header = ron::to_string(header).map_err(std::io::Error::other)?;
        writeln!(out, "{DEMO_MAGIC}")?;
        writeln!(out, "{header}")?;
        out.flush()?;
        Ok(DemoWriter {
            out,
            steps_since_flush: 0,
            kept_steps: 0,
            current_episode: None,
            current_episode_steps: 0,
        })
    }

    /// The demo's final name.
    pub fn path(&self) -> &Path {
        self.out.get_ref().target()
    }

    /// The file being written until [`DemoWriter::finish`]: `<path>.partial`.
    pub fn partial_path(&self) -> &Path {
        self.out.get_ref().partial()
    }

    /// Flushes and renames the demo into place (once; later calls do nothing).
    pub fn finish(&mut self) -> std::io::Result<()> {
        self.out.flush()?;
        self.out.get_mut().commit()
    }

    /// Steps kept so far (discarded episodes excluded).
    pub fn kept_steps(&self) -> u64 {
        self.kept_steps
    }

    /// Marks the start of episode `index`, drawn from `seed`.
    pub fn begin_episode(&mut self, index: u64, seed: u64) -> std::io::Result<()> {
        self.current_episode = Some((index, seed));
        self.current_episode_steps = 0;
        self.write_line(&DemoLine::Episode { index, seed })
    }

    pub fn step(&mut self, step: &DemoStep) -> std::io::Result<()> {
        let mut line = String::with_capacity(16 + 8 * step.obs.len());
        line.push_str("Step((episode:");
        write!(line, "{},step:{},obs:[", step.episode, step.step).ok();
        for (i, v) in step.obs.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            push_compact(&mut line, *v);
        }
        line.push_str("],action:");
        push_action(&mut line, &step.action);
        let terms = ron::to_string(&step.terms).map_err(std::io::Error::other)?;
        write!(
            line,
            ",reward:{},terms:{terms},terminated:{},truncated:{}",
            step.reward, step.terminated, step.truncated
        )
        .ok();
        if let Some(label) = step.label {
            line.push_str(",label:Some(");
            push_action(&mut line, &label);
            line.push(')');
        }
        line.push_str("))");
        writeln!(self.out, "{line}")?;
        self.kept_steps += 1;
        self.current_episode_steps += 1;
        self.steps_since_flush += 1;
        if self.steps_since_flush >= FLUSH_EVERY_STEPS {
            self.flush()?;
        }
        Ok(())
    }

    /// Throws the current episode's steps away (in the file: a `Discard` marker).
    pub fn discard_episode(&mut self) -> std::io::Result<()> {
        if let Some((index, _)) = self.current_episode {
            self.kept_steps -= self.current_episode_steps;
            self.current_episode_steps = 0;
            self.write_line(&DemoLine::Discard { index })?;
            self.flush()?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.steps_since_flush = 0;
        self.out.flush()
    }

    fn write_line(&mut self, line: &DemoLine) -> std::io::Result<()> {
        let text = ron::to_string(line).map_err(std::io::Error::other)?;
        writeln!(self.out, "{text}")
    }
}

impl Drop for DemoWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// An action as a tuple of its written entries ([`super::action_tuple`]), at full precision.
fn push_action(line: &mut String, action: &Action) {
    line.push('(');
    for (i, v) in action[..super::action_tuple::written_len(action)]
        .iter()
        .enumerate()
    {
        if i > 0 {
            line.push(',');
        }
        write!(line, "{v}").ok();
    }
    line.push(')');
}

/// Writes `v` with 4 decimals and no trailing zeros ("1", "0.5", "-0.1234"): observations
/// lie in [−1, 1], so this keeps them to 5e-5 while most one-hot entries take one byte.
fn push_compact(line: &mut String, v: f32) {
    let start = line.len();
    write!(line, "{v:.4}").ok();
    if line[start..].contains('.') {
        while line.ends_with('0') {
            line.pop();
        }
        if line.ends_with('.') {
            line.pop();
        }
    }
    if &line[start..] == "-0" {
        line.truncate(start);
        line.push('0');
    }
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_now_iso8601() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compact_floats_round_trip_to_5e_5() {
        for v in [
            0.0f32, 1.0, -1.0, 0.5, -0.123_456, 0.999_99, -0.000_01, 0.25,
        ] {
            let mut s = String::new();
            push_compact(&mut s, v);
            let back: f32 = s.parse().unwrap();
            assert!((back - v).abs() <= 5e-5, "{v} -> {s}");
        }
        let mut s = String::new();
        push_compact(&mut s, 1.0);
        assert_eq!(s, "1");
    }

    #[test]
    fn the_date_is_iso_8601() {
        let d = utc_now_iso8601();
        assert_eq!(d.len(), 20, "{d}");
        assert!(d.starts_with("20") && d.ends_with('Z'));
    }
}
