//! The experiment's CSV files on disk: appended as runs finish, rewritten whole, read back.
//!
//! `runs.csv` and `samples.csv` are appended to, then rewritten sorted; other tables are
//! rewritten whole.
//!
//! Every table is CSV written and read by the `csv` crate: a record per line (a quoted field may
//! span lines), fields quoted only where they hold a comma, a quote or a line break. An [`Appender`] adds the records of
//! one finished run and flushes them at once, so a crash or Ctrl-C loses at most the runs in
//! flight; a record cut short by a crash is dropped when the file is opened again.
//! [`read_table`] reads a file back, checking its header; [`rewrite`] replaces a file atomically
//! (a temporary file renamed over it) with rows in plan order.

use std::path::{Path, PathBuf};

use super::error::ExperimentError;

/// One CSV record: its fields, in column order.
pub type Record = Vec<String>;

/// The length of the complete records at the start of `bytes`, up to the last unquoted break.
///
/// A record cut short by a crash (no line break yet, or one inside a quoted field) lies beyond
/// it. A quote toggles between quoted and not (a doubled quote inside a quoted field toggles
/// twice), so this needs no parser.
fn complete_len(bytes: &[u8]) -> usize {
    let mut quoted = false;
    let mut end = 0;
    for (i, &b) in bytes.iter().enumerate() {
        match b {
            b'"' => quoted = !quoted,
            b'\n' if !quoted => end = i + 1,
            _ => {}
        }
    }
    end
}

/// A `csv` error about `path` as an [`ExperimentError::Io`].
fn csv_err(path: &Path) -> impl FnOnce(csv::Error) -> ExperimentError + '_ {
    move |e| ExperimentError::io(path)(e.into())
}

/// The complete records of a CSV file after its header; `None` if the file does not exist.
///
/// A last record without its line break (cut short by a crash) is left out. A header other than
/// `header` is an [`ExperimentError::Stale`] naming the file.
pub fn read_table(path: &Path, header: &[String]) -> Result<Option<Vec<Record>>, ExperimentError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(ExperimentError::io(path)(e)),
    };
    let complete = &text.as_bytes()[..complete_len(text.as_bytes())];
    // Rows are checked by whoever reads them (field counts and values), so a row of another
    // width is theirs to report, not a parse error here.
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(complete);
    let found = reader.headers().map_err(csv_err(path))?;
    if found.is_empty() {
        return Ok(Some(Vec::new()));
    }
    if !found.iter().eq(header.iter().map(String::as_str)) {
        return Err(ExperimentError::Stale(format!(
            "{} has other columns than this experiment writes (it was written by a different experiment \
             or version): use another --out folder, or --restart to discard it",
            path.display()
        )));
    }
    reader
        .records()
        .map(|r| r.map(|r| r.iter().map(String::from).collect()))
        .collect::<Result<Vec<Record>, csv::Error>>()
        .map(Some)
        .map_err(csv_err(path))
}

/// An append-only CSV file: every batch of records is flushed as it is written.
#[derive(Debug)]
pub struct Appender {
    path: PathBuf,
    writer: csv::Writer<std::fs::File>,
}

impl Appender {
    /// Open `path` for appending, writing `header` first if the file is new or empty.
    ///
    /// A last record cut short by a crash is cut off, so that the next record starts on a line of
    /// its own.
    pub fn open(path: &Path, header: &[String]) -> Result<Appender, ExperimentError> {
        let err = ExperimentError::io(path);
        let existing = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(err(e)),
        };
        let keep = complete_len(&existing);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(ExperimentError::io(path))?;
        if keep < existing.len() {
            file.set_len(keep as u64).map_err(ExperimentError::io(path))?;
        }
        let mut a = Appender {
            path: path.to_path_buf(),
            writer: csv::Writer::from_writer(file),
        };
        if keep == 0 {
            a.append(&[header.to_vec()])?;
        }
        Ok(a)
    }

    /// Append whole records and flush.
    pub fn append(&mut self, records: &[Record]) -> Result<(), ExperimentError> {
        for r in records {
            self.writer.write_record(r).map_err(csv_err(&self.path))?;
        }
        self.writer.flush().map_err(ExperimentError::io(&self.path))
    }
}

/// Replace `path` with `header` and `rows`, atomically.
pub fn rewrite(path: &Path, header: &[String], rows: impl IntoIterator<Item = Record>) -> Result<(), ExperimentError> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(header).map_err(csv_err(path))?;
    for r in rows {
        writer.write_record(&r).map_err(csv_err(path))?;
    }
    let bytes = writer
        .into_inner()
        .map_err(|e| ExperimentError::io(path)(e.into_error()))?;
    write_atomic(path, &bytes)
}

/// Write a file through a temporary sibling renamed over it, so readers never see half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExperimentError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(ExperimentError::io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(ExperimentError::io(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(fields: &[&str]) -> Record {
        fields.iter().map(|f| f.to_string()).collect()
    }

    #[test]
    fn fields_are_quoted_only_where_needed_and_read_back() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("t.csv");
        let header = rec(&["a", "b", "c", "d", "e"]);
        let row = rec(&["plain", "a,b", "say \"hi\"", "", "two\nlines, and a comma"]);
        rewrite(&path, &header, [row.clone()]).expect("rewrite");
        assert_eq!(
            std::fs::read_to_string(&path).expect("read"),
            "a,b,c,d,e\nplain,\"a,b\",\"say \"\"hi\"\"\",,\"two\nlines, and a comma\"\n"
        );
        assert_eq!(read_table(&path, &header).expect("read"), Some(vec![row]));
    }

    #[test]
    fn a_record_cut_short_is_dropped_on_reopen() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.csv");
        let header = rec(&["a", "b"]);
        let mut a = Appender::open(&path, &header).expect("open");
        a.append(&[rec(&["1", "2"])]).expect("append");
        drop(a);
        // A crash in the middle of a record, once before its line break and once inside a
        // quoted field that holds one.
        for cut in ["3,", "3,\"x\ny"] {
            let mut text = std::fs::read(&path).expect("read");
            text.extend_from_slice(cut.as_bytes());
            std::fs::write(&path, text).expect("write");
            assert_eq!(read_table(&path, &header).expect("read"), Some(vec![rec(&["1", "2"])]));
            drop(Appender::open(&path, &header).expect("reopen"));
            assert_eq!(std::fs::read_to_string(&path).expect("read"), "a,b\n1,2\n");
        }
        let mut a = Appender::open(&path, &header).expect("reopen");
        a.append(&[rec(&["5", "6\n7"])]).expect("append");
        assert_eq!(std::fs::read_to_string(&path).expect("read"), "a,b\n1,2\n5,\"6\n7\"\n");
        assert_eq!(
            read_table(&path, &header).expect("read"),
            Some(vec![rec(&["1", "2"]), rec(&["5", "6\n7"])])
        );
        let other = rec(&["a"]);
        assert!(matches!(read_table(&path, &other), Err(ExperimentError::Stale(_))));
    }
}
