//! The one check in a real browser: the report loads in headless Chromium without script errors and
//! lays out every figure (the page's script writes `data-figures` and `data-errors` on `<body>`).

mod common;

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nullstiff_reports::render;
use scraper::{Html, Selector};

const CHROMIUM: &str = "/usr/bin/chromium";
/// A watchdog, not a speed target: Chromium is killed if it hangs.
const TIMEOUT: Duration = Duration::from_secs(120);

#[test]
fn report_loads_in_headless_chromium_without_errors() {
    assert!(
        Path::new(CHROMIUM).exists(),
        "{CHROMIUM} not found; this check needs Chromium: apt-get install -y chromium"
    );
    let (input, robot) = common::fixture("mrr-r1");
    let dir = common::out_dir("browser-mrr-r1");
    let files = render(&input, &robot, &dir).unwrap();
    let profile = dir.join("chromium-profile");
    let mut child = Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--no-first-run",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,4000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", files.html.canonicalize().unwrap().display()))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Read on a thread: the DOM is larger than a pipe buffer.
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut dom = String::new();
        stdout.read_to_string(&mut dom).map(|_| dom)
    });
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            panic!("chromium did not finish within {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let dom = reader.join().unwrap().unwrap();
    assert!(status.success(), "chromium exited with {status}");

    let doc = Html::parse_document(&dom);
    let body = doc
        .select(&Selector::parse("body").unwrap())
        .next()
        .expect("no <body> in the dumped DOM");
    let attr = |name: &str| body.value().attr(name).map(str::to_string);
    assert_eq!(
        attr("data-errors").as_deref(),
        Some("0"),
        "script errors in the page"
    );
    assert_eq!(
        attr("data-figures"),
        Some(files.figures.len().to_string()),
        "figures laid out with a size, of {}",
        files.figures.len()
    );
}
