//! The report's page in a real browser: Debian's Chromium, headless and
//! without a GPU, opens the `index.html` of two short closed loops with the
//! page's self-test (`#selftest`) and the test checks what the page wrote:
//! no script error, a 3-D view with a canvas and a time slider per run, and
//! a picture that changes when the slider moves. A screenshot is kept next
//! to the report (`target/tmp/browser-report/screenshot.png`).
//!
//! Without Chromium the test is skipped with a notice; under `CI=true` a
//! missing browser fails it (`.ci/run` installs the package). The variable
//! `CHROMIUM` names another browser binary than `/usr/bin/chromium`.

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use robot_arm::report::write_report;
use robot_arm::{Scenario, SchedulerKind, run_scenario};

const CHROMIUM: &str = "/usr/bin/chromium";

/// How long one browser run may take before the test gives up on it.
const BROWSER_TIMEOUT: Duration = Duration::from_secs(90);

/// The browser, or `None` (after a notice) when the test is to be skipped.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("CHROMIUM").map_or_else(|| PathBuf::from(CHROMIUM), PathBuf::from);
    if path.is_file() {
        return Some(path);
    }
    let path = path.display();
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{path} is missing under CI=true: .ci/run installs Debian's chromium package"
    );
    // Written to stderr itself, not through `eprintln!`, so that the test
    // harness does not capture the notice of a passing test.
    let _ = writeln!(
        std::io::stderr(),
        "browser test skipped: {path} is missing (apt-get install chromium)"
    );
    None
}

/// Runs the browser headless on `url` with `extra` arguments and a fresh
/// profile, and returns its output; panics after [`BROWSER_TIMEOUT`].
fn run_chromium(browser: &Path, profile: &Path, extra: &[&str], url: &str) -> Output {
    let _ = fs::remove_dir_all(profile);
    fs::create_dir_all(profile).unwrap();
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("chromium starts");
    let started = Instant::now();
    // Read the pipes on threads so that a full pipe cannot stall the browser.
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut b = Vec::new();
        std::io::Read::read_to_end(&mut stdout, &mut b).map(|_| b)
    });
    let err = std::thread::spawn(move || {
        let mut b = Vec::new();
        std::io::Read::read_to_end(&mut stderr, &mut b).map(|_| b)
    });
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > BROWSER_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium took more than {BROWSER_TIMEOUT:?} on {url}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    Output {
        status,
        stdout: out.join().unwrap().unwrap(),
        stderr: err.join().unwrap().unwrap(),
    }
}

/// The text of the element `<pre id="selftest-result" ...>` in the dumped
/// DOM, with the serialiser's entities decoded.
fn selftest_result(dom: &str) -> Option<String> {
    let start = dom.find("id=\"selftest-result\"")?;
    let body = &dom[start..];
    let body = &body[body.find('>')? + 1..];
    let text = &body[..body.find("</pre>")?];
    Some(
        text.replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&quot;", "\"")
            .replace("&amp;", "&"),
    )
}

#[test]
fn report_page_works_in_headless_chromium() {
    let Some(browser) = chromium() else {
        return;
    };
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/obstacle-on-path.toml");
    let mut scenario = Scenario::load(file).expect("the shipped scenario loads");
    scenario.simulation.duration = 4.0;
    let traces: Vec<_> = [SchedulerKind::Fixed, SchedulerKind::FUZZY]
        .into_iter()
        .map(|k| run_scenario(&scenario, &k, |_, _| {}).expect("the loop runs"))
        .collect();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-report");
    let _ = fs::remove_dir_all(&dir);
    let files = write_report(&dir, &traces).expect("the report is written");
    let index = fs::canonicalize(&files.index_html).unwrap();
    let url = format!("file://{}#selftest", index.display());
    let profile = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-profile");

    let dump = run_chromium(&browser, &profile, &["--dump-dom"], &url);
    let dom = String::from_utf8_lossy(&dump.stdout);
    let log = String::from_utf8_lossy(&dump.stderr);
    assert!(
        dump.status.success(),
        "chromium failed: {}\n{log}",
        dump.status
    );
    let result = selftest_result(&dom)
        .unwrap_or_else(|| panic!("no self-test result in the page; browser log:\n{log}"));
    let result: serde_json::Value = serde_json::from_str(&result)
        .unwrap_or_else(|e| panic!("self-test result {result:?} is not JSON: {e}"));
    assert_eq!(
        result["errors"],
        serde_json::json!([]),
        "script errors: {result}"
    );
    // Console messages the page did not see (e.g. a syntax error before the
    // recorder ran) still reach the browser's log.
    for line in log.lines().filter(|l| l.contains("CONSOLE")) {
        assert!(
            !line.contains("Uncaught") && !line.contains("Error"),
            "console error: {line}"
        );
    }
    let views = result["views"].as_array().expect("a list of views");
    assert_eq!(views.len(), traces.len(), "one 3-D view per run: {result}");
    for view in views {
        assert_eq!(view["canvas"], true, "{view}");
        assert_eq!(view["slider"], true, "{view}");
        assert_eq!(view["frames"], scenario.steps(), "{view}");
        assert_eq!(view["frame"], scenario.steps() / 2, "{view}");
        assert_eq!(
            view["changed"], true,
            "moving the slider left the picture as it was: {view}"
        );
    }

    let screenshot = dir.join("screenshot.png");
    let shot_arg = format!("--screenshot={}", screenshot.display());
    let shot = run_chromium(
        &browser,
        &profile,
        &[&shot_arg, "--window-size=1280,1000"],
        &url,
    );
    assert!(
        shot.status.success(),
        "chromium failed: {}\n{}",
        shot.status,
        String::from_utf8_lossy(&shot.stderr)
    );
    let png = fs::read(&screenshot).expect("the screenshot is written");
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    let _ = fs::remove_dir_all(&profile);
    eprintln!("screenshot: {}", screenshot.display());
}
