"""The `ingest` stage: raw head-tracking logs (one file per participant) -> validated samples.parquet.

Every `*.csv`, `*.txt` and `*.csv.gz` in the input folder is one participant (the id is the file name
without those endings). Each file is read with pyarrow's CSV reader as laid out by a `FormatProfile`,
cleaned row by row, and the kept rows of all files go to one `samples.parquet`:

    participant (string), time_s (float64), yaw_deg, pitch_deg, roll_deg (float64, signed degrees in
    (-180, 180], 0 = straight ahead, + = right / Unity's sign for pitch and roll), tracked (bool, always
    true for kept rows), source_row (int64, the 1-based physical line in the source file).

When the profile maps no pitch or roll column, those columns are written as 0.0.

Which entries are read. Every entry is looked at without being opened: a symbolic link that resolves
outside the input folder is quarantined by name, never read or copied; a dangling link, a folder, a
FIFO or a device named like a log is listed as `skipped` with its reason (and does not count as a
file); a file whose participant id is not SAFE_PARTICIPANT (1-64 ASCII letters, digits, `_ . -`) is
quarantined. One recording is one participant: a link to a file another entry reads, and a file
byte-identical to an earlier one by name (its sha256, also in the report), are `skipped` with the name
of the one read. A file over `ingest.max_file_mb` (decompressed; a .gz is inflated only that far) is
quarantined unread. Names are shown escaped (`display_name`), so a newline or a byte that is not
UTF-8 in a name cannot break a log line or the report.

Cleaning rules. Each dropped row is attributed to the FIRST rule it fails, in this fixed order
(`RULES`), and counted per file in ingest_report.json:

1. overlong_line         a line over MAX_LINE_BYTES (64 KiB; a log line is well under 1 KiB).
2. truncated_final_line  the last physical line has no newline terminator and has the wrong number of
                         fields or a field that does not parse (a logger stopped mid-write).
3. unparseable           the wrong number of fields, an empty line, or a mapped field that is empty,
                         not a number (an integer for ns / dotnet_ticks times; 0/1 or true/false for
                         `tracked`), not finite, or an angle beyond +-MAX_ABS_ANGLE (1e4).
4. outlier_timestamp     a glitched time: up to MAX_OUTLIER_RUN rows more than TIME_JUMP_S (1 s) outside
                         the times of the rows around them, or a last row an hour after the one before.
5. duplicate_timestamp   the same time as an earlier row (the first one is kept).
6. backwards_timestamp   a time not after the latest earlier row's (the out-of-order rows are dropped,
                         the rows after them are kept once time passes the latest again).
7. tracking_lost         `tracked` false, a quaternion whose norm is off 1 by more than 1e-3, or an
                         orientation repeated bit-for-bit over 0.5 s or more (the first row of such a run
                         is the last real pose and is kept; its held copies are dropped).

Rules 4-7 only look at the rows that passed the rules before them, so for example a frozen run is
measured on rows that are already in time order. For every file, rows kept + rows dropped = rows read
(every physical line after `skip_rows` and the header), checked in code.

A logger restart (time goes back by more than 1 s and goes on from there for RESTART_MIN_ROWS rows of
times never seen before) quarantines the file: its two parts cannot be placed on one timeline without
guessing the gap. Rows that repeat earlier times are duplicates however many there are (a block written
twice), not a restart. A quarantined file's rows still count as read (rows_quarantined). A file
that keeps rows but loses more than `ingest.max_drop_fraction` of them is `degraded`: written, and
named with its main rule in a WARNING and in the report. A file of euler yaw that all lies within
+-2 pi under `angle_unit: deg` gets a "looks like radians" warning in the report, and one whose median
sample interval lies outside PLAUSIBLE_INTERVAL_S (epoch nanoseconds under `time_unit: s`) an
"implausible sample interval" warning. NUL bytes at the end of a file (power lost mid-write) are one
unterminated last line, so truncated_final_line drops them and the rows before them are kept.

A file that cannot be used at all (empty, not text, a column the profile maps is missing, no row
survives the rules) is quarantined: copied to OUTPUT/quarantine/ with its reason in the report. The
stage fails, after writing the report, only when no file is usable or more than `max_bad_fraction`
of the files are quarantined. An output folder that cannot be written is refused before any work.

The package, one module per concern, each importing only those above it in this list:

    report.py    the rule names (RULES), a file's FileReport, Unusable (a quarantine reason), the report json
    files.py     the input folder's entries (which are read), participant ids, printable names, a log's bytes
    layout.py    where the data is in a log: delimiter sniffing, header, field count, the mapped columns
    parse.py     pyarrow's read of the mapped columns into numpy, with a bad-row mask per field
    convert.py   the kept rows as samples: seconds, signed degrees, the samples table (SAMPLES_SCHEMA)
    rules.py     the cleaning rules, in order, on a parsed log, and its samples table and report (clean_log)
    stage.py     one file (ingest_file, ingest_bytes) and the folder (run_ingest)
"""

from gazemimic.data.ingest.convert import SAMPLES_SCHEMA
from gazemimic.data.ingest.report import RULES, FileReport
from gazemimic.data.ingest.stage import QUARANTINE_DIR, REPORT_FILE, SAMPLES_FILE, ingest_bytes, ingest_file, run_ingest

__all__ = [
    "QUARANTINE_DIR",
    "REPORT_FILE",
    "RULES",
    "SAMPLES_FILE",
    "SAMPLES_SCHEMA",
    "FileReport",
    "ingest_bytes",
    "ingest_file",
    "run_ingest",
]
