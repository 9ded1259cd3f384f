//! The sensor's calibration: counts per N and per N·m, given or read from its `netftapi2.xml`.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::error::{AcquireError, Result};
use crate::netft::RdtRecord;

/// Calibration: counts per newton and counts per newton-metre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Calibration {
    /// Counts per N.
    pub counts_per_force: f64,
    /// Counts per N·m.
    pub counts_per_torque: f64,
}

impl CalibrationSource {
    /// The calibration the command line gives: both factors, else the sensor's `netftapi2.xml` on
    /// `http_port`.
    pub fn from_flags(
        counts_per_force: Option<f64>,
        counts_per_torque: Option<f64>,
        http_port: u16,
    ) -> Result<Self> {
        Ok(match (counts_per_force, counts_per_torque) {
            (Some(f), Some(t)) => Self::Fixed(Calibration::new(f, t)?),
            _ => Self::Http { port: http_port },
        })
    }
}

/// The counts per unit a calibration may have (counts per N, counts per N·m). Real sensors have
/// 10² to 10⁷; outside this range a factor is a typo or a broken `netftapi2.xml`, and one near zero
/// would publish ±inf.
pub const COUNTS_PER_UNIT_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e9;

impl Calibration {
    /// Fails unless both factors are finite and within [`COUNTS_PER_UNIT_RANGE`]; the error names the
    /// command-line flag.
    pub fn new(counts_per_force: f64, counts_per_torque: f64) -> Result<Self> {
        Self::checked(counts_per_force, counts_per_torque)
            .map_err(|(name, v)| AcquireError::Config(format!("--{name} {v:?}: {}", range_message())))
    }

    /// The calibration, or the field (`counts-per-force`, `counts-per-torque`) and value out of range.
    fn checked(
        counts_per_force: f64,
        counts_per_torque: f64,
    ) -> std::result::Result<Self, (&'static str, f64)> {
        for (name, v) in [
            ("counts-per-force", counts_per_force),
            ("counts-per-torque", counts_per_torque),
        ] {
            if !COUNTS_PER_UNIT_RANGE.contains(&v) {
                return Err((name, v));
            }
        }
        Ok(Self {
            counts_per_force,
            counts_per_torque,
        })
    }

    /// Force (N) and torque (N·m) of a record.
    pub fn convert(&self, record: &RdtRecord) -> ([f64; 3], [f64; 3]) {
        let c = record.counts.map(f64::from);
        (
            [c[0], c[1], c[2]].map(|v| v / self.counts_per_force),
            [c[3], c[4], c[5]].map(|v| v / self.counts_per_torque),
        )
    }
}

fn range_message() -> String {
    format!(
        "counts per unit must be a number from {:e} to {:e}",
        COUNTS_PER_UNIT_RANGE.start(),
        COUNTS_PER_UNIT_RANGE.end()
    )
}

/// The text inside the first `<tag>...</tag>` of an XML text.
fn xml_text<'a>(xml: &'a str, tag: &str) -> Option<&'a str> {
    let open = format!("<{tag}>");
    let start = xml.find(&open)? + open.len();
    let rest = xml.get(start..)?;
    Some(rest.get(..rest.find('<')?)?.trim())
}

/// The calibration in a `netftapi2.xml` (`<cfgcpf>`, `<cfgcpt>`); the error names the element that is
/// missing, not a number or out of [`COUNTS_PER_UNIT_RANGE`].
pub fn parse_netftapi2(xml: &str) -> std::result::Result<Calibration, String> {
    let number = |tag: &str| -> std::result::Result<f64, String> {
        let text = xml_text(xml, tag).ok_or_else(|| format!("netftapi2.xml has no <{tag}>"))?;
        text.parse()
            .map_err(|_| format!("netftapi2.xml <{tag}> {text:?} is not a number"))
    };
    let (cpf, cpt) = (number("cfgcpf")?, number("cfgcpt")?);
    Calibration::checked(cpf, cpt).map_err(|(name, v)| {
        let tag = if name == "counts-per-force" {
            "cfgcpf"
        } else {
            "cfgcpt"
        };
        format!("netftapi2.xml <{tag}> ({name}) {v:?}: {}", range_message())
    })
}

/// Longest response head (status line and headers) accepted.
const MAX_HEAD_BYTES: usize = 16 * 1024;
/// Longest body accepted: the file is a few kB.
const MAX_BODY_BYTES: usize = 1 << 20;

/// The status line and the headers of an HTTP response that matter here.
#[derive(Debug, Clone, PartialEq, Eq)]
struct ResponseHead {
    /// The status line, e.g. `HTTP/1.0 200 OK`.
    status_line: String,
    /// The status code.
    status: u16,
    /// `Content-Length`, if given.
    content_length: Option<usize>,
}

/// Where the head ends and the body begins: the index after the blank line (`\r\n\r\n`, or a bare
/// `\n\n` from a sloppy server).
fn head_end(bytes: &[u8]) -> Option<usize> {
    let crlf = bytes.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4);
    let lf = bytes.windows(2).position(|w| w == b"\n\n").map(|i| i + 2);
    match (crlf, lf) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Parses the head (everything before the blank line).
fn parse_head(head: &[u8]) -> std::result::Result<ResponseHead, String> {
    let text = std::str::from_utf8(head).map_err(|_| "HTTP response head is not text".to_owned())?;
    let mut lines = text.lines();
    let status_line = lines.next().unwrap_or_default().trim().to_owned();
    let mut parts = status_line.split_whitespace();
    let version = parts.next().unwrap_or_default();
    let status = parts.next().and_then(|c| c.parse::<u16>().ok());
    let Some(status) = status.filter(|_| version.starts_with("HTTP/1.")) else {
        return Err(format!("not an HTTP response: {status_line:?}"));
    };
    let mut content_length = None;
    for line in lines {
        let Some((name, value)) = line.split_once(':') else {
            continue;
        };
        let (name, value) = (name.trim(), value.trim());
        if name.eq_ignore_ascii_case("content-length") {
            let len = value
                .parse::<usize>()
                .map_err(|_| format!("HTTP Content-Length {value:?} is not a number"))?;
            if len > MAX_BODY_BYTES {
                return Err(format!(
                    "HTTP body of {len} bytes refused (at most {MAX_BODY_BYTES})"
                ));
            }
            content_length = Some(len);
        } else if name.eq_ignore_ascii_case("transfer-encoding") && !value.eq_ignore_ascii_case("identity") {
            // An HTTP/1.0 request must not get one; decoding it is not worth the code.
            return Err(format!("HTTP Transfer-Encoding {value:?} is not supported"));
        }
    }
    Ok(ResponseHead {
        status_line,
        status,
        content_length,
    })
}

/// Reads one HTTP response from `stream` by `deadline`: the head, then the body, `Content-Length`
/// bytes of it or, without one, up to the end of the stream; a head or body over its limit is refused.
fn read_response(
    stream: &mut TcpStream,
    deadline: Instant,
) -> std::result::Result<(ResponseHead, Vec<u8>), String> {
    let mut bytes = Vec::new();
    let mut chunk = [0u8; 8192];
    let mut head: Option<(ResponseHead, usize)> = None;
    loop {
        if let Some((h, start)) = &head {
            let body_len = bytes.len().saturating_sub(*start);
            if h.content_length.is_some_and(|n| body_len >= n) {
                break;
            }
            if body_len > MAX_BODY_BYTES {
                return Err(format!("HTTP body over {MAX_BODY_BYTES} bytes refused"));
            }
        } else if let Some(end) = head_end(&bytes) {
            let h = parse_head(bytes.get(..end).unwrap_or_default())?;
            head = Some((h, end));
            continue;
        } else if bytes.len() > MAX_HEAD_BYTES {
            return Err(format!("HTTP head over {MAX_HEAD_BYTES} bytes refused"));
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err("HTTP: no complete response before the deadline".into());
        }
        stream
            .set_read_timeout(Some(left))
            .map_err(|e| format!("HTTP: {e}"))?;
        let n = match stream.read(&mut chunk) {
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Err("HTTP: no complete response before the deadline".into());
            }
            Err(e) => return Err(format!("HTTP response: {e}")),
        };
        if n == 0 {
            match &head {
                Some((h, _)) if h.content_length.is_none() => break,
                Some((h, start)) => {
                    return Err(format!(
                        "HTTP body ended after {} of its {} bytes",
                        bytes.len().saturating_sub(*start),
                        h.content_length.unwrap_or_default()
                    ));
                }
                None => return Err("HTTP response ended before its headers did".into()),
            }
        }
        bytes.extend_from_slice(chunk.get(..n).unwrap_or_default());
    }
    let Some((h, start)) = head else {
        return Err("HTTP response without headers".into());
    };
    let mut body = bytes.split_off(start.min(bytes.len()));
    if let Some(n) = h.content_length {
        body.truncate(n);
    }
    Ok((h, body))
}

/// Reads the calibration from `http://addr/netftapi2.xml` (plain HTTP/1.0 over `TcpStream`); the
/// whole exchange (connect, request, response) has `timeout` in total.
pub fn fetch_calibration(addr: SocketAddr, timeout: Duration) -> Result<Calibration> {
    let fail = |message: String| AcquireError::Sensor {
        host: addr.to_string(),
        message,
    };
    let deadline = Instant::now()
        .checked_add(timeout)
        .ok_or_else(|| fail(format!("HTTP timeout {timeout:?} is too long")))?;
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).map_err(|e| fail(format!("HTTP connect: {e}")))?;
    let left = deadline
        .saturating_duration_since(Instant::now())
        .max(Duration::from_millis(1));
    stream
        .set_write_timeout(Some(left))
        .map_err(|e| fail(format!("HTTP: {e}")))?;
    let request = format!(
        "GET /netftapi2.xml HTTP/1.0\r\nHost: {}\r\nConnection: close\r\n\r\n",
        addr.ip()
    );
    stream
        .write_all(request.as_bytes())
        .map_err(|e| fail(format!("HTTP request: {e}")))?;
    let (head, body) = read_response(&mut stream, deadline).map_err(fail)?;
    if head.status != 200 {
        return Err(fail(format!("HTTP: {}", head.status_line)));
    }
    parse_netftapi2(&String::from_utf8_lossy(&body)).map_err(fail)
}

/// Where the calibration comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrationSource {
    /// Given.
    Fixed(Calibration),
    /// Read from `netftapi2.xml` on this HTTP port of the sensor.
    Http {
        /// The port (80 on a real sensor).
        port: u16,
    },
}

#[cfg(test)]
mod tests {
    use std::net::TcpListener;

    use super::*;

    /// A web server for one request: reads the request head, writes `parts` one after the other
    /// (with a pause between, so that the client reads them apart), then holds the connection open
    /// for `hold` before closing it.
    fn serve(parts: Vec<Vec<u8>>, hold: Duration) -> (SocketAddr, std::thread::JoinHandle<String>) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let server = std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            let mut req = Vec::new();
            let mut buf = [0u8; 512];
            while !req.windows(4).any(|w| w == b"\r\n\r\n") {
                let n = s.read(&mut buf).unwrap();
                assert!(n > 0, "request cut short");
                req.extend_from_slice(&buf[..n]);
            }
            for part in parts {
                // The client may have given up (a refused body): its close is not the test's failure.
                if s.write_all(&part).and_then(|()| s.flush()).is_err() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            std::thread::sleep(hold);
            String::from_utf8_lossy(&req).into_owned()
        });
        (addr, server)
    }

    const XML: &str = "<netft><cfgcpf>1000000</cfgcpf><cfgcpt>2000</cfgcpt></netft>";

    #[test]
    fn calibration_comes_from_netftapi2_over_http() {
        let xml = "<netft><cfgcpf>1000000</cfgcpf><cfgcpt> 1000000.5 </cfgcpt></netft>";
        assert_eq!(
            parse_netftapi2(xml),
            Ok(Calibration::new(1e6, 1_000_000.5).unwrap())
        );
        assert_eq!(
            parse_netftapi2("<netft></netft>"),
            Err("netftapi2.xml has no <cfgcpf>".into())
        );
        assert_eq!(
            parse_netftapi2("<cfgcpf>x</cfgcpf><cfgcpt>1</cfgcpt>"),
            Err("netftapi2.xml <cfgcpf> \"x\" is not a number".into())
        );

        let (addr, server) = serve(
            vec![format!("HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\n\r\n{XML}").into_bytes()],
            Duration::ZERO,
        );
        let cal = fetch_calibration(addr, Duration::from_secs(10)).unwrap();
        assert!(
            server
                .join()
                .unwrap()
                .starts_with("GET /netftapi2.xml HTTP/1.0\r\n")
        );
        assert_eq!(cal, Calibration::new(1e6, 2000.0).unwrap());
        // Nothing listening: an error, not a hang.
        let closed = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
        assert!(fetch_calibration(closed, Duration::from_secs(2)).is_err());
    }

    #[test]
    fn the_head_and_the_body_are_read_apart() {
        let head = parse_head(b"HTTP/1.1 200 OK\r\ncontent-length:  42 \r\nX-A: b:c\r\n").unwrap();
        assert_eq!(
            head,
            ResponseHead {
                status_line: "HTTP/1.1 200 OK".into(),
                status: 200,
                content_length: Some(42),
            }
        );
        assert_eq!(head_end(b"HTTP/1.0 200 OK\r\nA: b\r\n\r\n<x>\n\n</x>"), Some(25));
        assert_eq!(head_end(b"HTTP/1.0 200 OK\nA: b\n\nbody"), Some(22));
        assert_eq!(head_end(b"HTTP/1.0 200 OK\r\nA: b\r\n"), None);
        assert!(parse_head(b"SSH-2.0-OpenSSH\r\n").is_err());
        assert!(parse_head(b"HTTP/1.1 200 OK\r\nContent-Length: lots\r\n").is_err());
        assert!(parse_head(b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n").is_err());

        // The status line, the headers and the body in separate writes, the body in two pieces;
        // Content-Length ends the body even though the server keeps the connection open and sends
        // bytes beyond it.
        let body = XML.as_bytes();
        let (addr, server) = serve(
            vec![
                b"HTTP/1.1 200 OK\r\n".to_vec(),
                format!("Content-Length: {}\r\n\r\n", body.len()).into_bytes(),
                body[..20].to_vec(),
                [&body[20..], b"<cfgcpf>1</cfgcpf>"].concat(),
            ],
            Duration::from_secs(2),
        );
        assert_eq!(
            fetch_calibration(addr, Duration::from_secs(10)).unwrap(),
            Calibration::new(1e6, 2000.0).unwrap()
        );
        server.join().unwrap();
    }

    #[test]
    fn a_body_without_content_length_ends_with_the_connection() {
        let (addr, server) = serve(
            vec![
                b"HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\n\r\n<netft><cfgcpf>250000".to_vec(),
                b"</cfgcpf><cfgcpt>4000</cfgcpt></netft>".to_vec(),
            ],
            Duration::ZERO,
        );
        assert_eq!(
            fetch_calibration(addr, Duration::from_secs(10)).unwrap(),
            Calibration::new(250_000.0, 4000.0).unwrap()
        );
        server.join().unwrap();

        // Content-Length promised more than came.
        let (_, err) = fetch_error(
            vec![format!("HTTP/1.0 200 OK\r\nContent-Length: 500\r\n\r\n{XML}").into_bytes()],
            Duration::ZERO,
            Duration::from_secs(10),
        );
        assert!(err.contains("HTTP body ended after 60 of its 500 bytes"), "{err}");
    }

    /// What fetching fails with from a server that sends `parts` (then holds for `hold`), within `deadline`.
    fn fetch_error(parts: Vec<Vec<u8>>, hold: Duration, deadline: Duration) -> (SocketAddr, String) {
        let (addr, server) = serve(parts, hold);
        let err = fetch_calibration(addr, deadline).unwrap_err().to_string();
        server.join().unwrap();
        (addr, err)
    }

    #[test]
    fn a_huge_body_a_bad_status_or_a_stalled_server_is_refused() {
        let (_, err) = fetch_error(
            vec![b"HTTP/1.0 200 OK\r\nContent-Length: 10000000\r\n\r\n<netft>".to_vec()],
            Duration::ZERO,
            Duration::from_secs(10),
        );
        assert!(err.contains("HTTP body of 10000000 bytes refused"), "{err}");

        // No Content-Length and no end: refused past 1 MiB, not read forever.
        let mut parts = vec![b"HTTP/1.0 200 OK\r\n\r\n".to_vec()];
        parts.extend(std::iter::repeat_n(vec![b' '; 256 * 1024], 8));
        let (_, err) = fetch_error(parts, Duration::ZERO, Duration::from_secs(10));
        assert!(err.contains("HTTP body over 1048576 bytes refused"), "{err}");

        let (addr, err) = fetch_error(
            vec![b"HTTP/1.0 404 Not Found\r\nContent-Length: 0\r\n\r\n".to_vec()],
            Duration::ZERO,
            Duration::from_secs(10),
        );
        assert!(
            err.contains(&format!("Net F/T sensor {addr}: HTTP: HTTP/1.0 404 Not Found")),
            "{err}"
        );

        // Headers, then nothing while the connection stays open: the total deadline ends it.
        let (_, err) = fetch_error(
            vec![b"HTTP/1.0 200 OK\r\nContent-Length: 60\r\n\r\n<netft>".to_vec()],
            Duration::from_secs(2),
            Duration::from_millis(300),
        );
        assert!(err.contains("no complete response before the deadline"), "{err}");
    }

    #[test]
    fn absurd_factors_are_refused_naming_the_sensor_and_the_field() {
        assert!(Calibration::new(1e-3, 1e9).is_ok(), "the range's ends are in it");
        for bad in [1e-300, 0.0, -1.0, f64::INFINITY, f64::NAN, 1e10, 9e-4] {
            let err = Calibration::new(bad, 1e4).unwrap_err();
            assert!(err.is_usage(), "{err}");
            assert!(err.to_string().contains(": --counts-per-force "), "{err}");
            let err = Calibration::new(1e6, bad).unwrap_err();
            assert!(err.to_string().contains(": --counts-per-torque "), "{err}");
        }
        assert_eq!(
            parse_netftapi2("<cfgcpf>1e6</cfgcpf><cfgcpt>1e-300</cfgcpt>"),
            Err(
                "netftapi2.xml <cfgcpt> (counts-per-torque) 1e-300: counts per unit must be a number \
                 from 1e-3 to 1e9"
                    .into()
            )
        );
        let (addr, err) = fetch_error(
            vec![b"HTTP/1.0 200 OK\r\n\r\n<netft><cfgcpf>1e-300</cfgcpf><cfgcpt>1</cfgcpt></netft>".to_vec()],
            Duration::ZERO,
            Duration::from_secs(10),
        );
        assert!(
            err.starts_with(&format!(
                "Net F/T sensor {addr}: netftapi2.xml <cfgcpf> (counts-per-force) 1e-300"
            )),
            "{err}"
        );
    }

    #[test]
    fn the_command_line_calibration_needs_both_factors() {
        assert_eq!(
            CalibrationSource::from_flags(Some(1e6), Some(2e3), 80).unwrap(),
            CalibrationSource::Fixed(Calibration::new(1e6, 2e3).unwrap())
        );
        assert_eq!(
            CalibrationSource::from_flags(None, None, 8080).unwrap(),
            CalibrationSource::Http { port: 8080 }
        );
        assert!(CalibrationSource::from_flags(Some(-1.0), Some(2e3), 80).is_err());
    }
}
