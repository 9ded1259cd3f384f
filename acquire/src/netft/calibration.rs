//! The sensor's calibration: counts per N and per N·m, given or read from its `netftapi2.xml`.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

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

impl Calibration {
    /// Fails unless both factors are finite and positive.
    pub fn new(counts_per_force: f64, counts_per_torque: f64) -> Result<Self> {
        for (name, v) in [
            ("counts-per-force", counts_per_force),
            ("counts-per-torque", counts_per_torque),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(AcquireError::Config(format!(
                    "--{name} {v}: must be a positive number"
                )));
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

/// The number inside the first `<tag>...</tag>` of an XML text.
fn xml_number(xml: &str, tag: &str) -> Option<f64> {
    let open = format!("<{tag}>");
    let start = xml.find(&open)? + open.len();
    let end = start + xml[start..].find('<')?;
    xml[start..end].trim().parse().ok()
}

/// The calibration in a `netftapi2.xml` (`<cfgcpf>`, `<cfgcpt>`).
pub fn parse_netftapi2(xml: &str) -> Option<Calibration> {
    Calibration::new(xml_number(xml, "cfgcpf")?, xml_number(xml, "cfgcpt")?).ok()
}

/// Reads the calibration from `http://addr/netftapi2.xml` (plain HTTP/1.0 over `TcpStream`).
pub fn fetch_calibration(addr: SocketAddr, timeout: Duration) -> Result<Calibration> {
    let fail = |message: String| AcquireError::Sensor {
        host: addr.to_string(),
        message,
    };
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).map_err(|e| fail(format!("HTTP connect: {e}")))?;
    stream
        .set_read_timeout(Some(timeout))
        .and_then(|()| stream.set_write_timeout(Some(timeout)))
        .map_err(|e| fail(format!("HTTP: {e}")))?;
    let request = format!(
        "GET /netftapi2.xml HTTP/1.0\r\nHost: {}\r\nConnection: close\r\n\r\n",
        addr.ip()
    );
    stream
        .write_all(request.as_bytes())
        .map_err(|e| fail(format!("HTTP request: {e}")))?;
    let mut body = Vec::new();
    // At most 1 MiB: the file is a few kB.
    (&mut stream)
        .take(1 << 20)
        .read_to_end(&mut body)
        .map_err(|e| fail(format!("HTTP response: {e}")))?;
    let text = String::from_utf8_lossy(&body);
    if !text.starts_with("HTTP/1.") || !text.lines().next().is_some_and(|l| l.contains(" 200")) {
        return Err(fail(format!(
            "HTTP: {}",
            text.lines().next().unwrap_or("no response")
        )));
    }
    parse_netftapi2(&text).ok_or_else(|| fail("netftapi2.xml has no positive <cfgcpf> and <cfgcpt>".into()))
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

    #[test]
    fn calibration_comes_from_netftapi2_over_http() {
        let xml = "<netft><cfgcpf>1000000</cfgcpf><cfgcpt> 1000000.5 </cfgcpt></netft>";
        assert_eq!(
            parse_netftapi2(xml),
            Some(Calibration::new(1e6, 1_000_000.5).unwrap())
        );
        assert_eq!(parse_netftapi2("<netft></netft>"), None);

        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let server = std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            let mut req = [0u8; 512];
            let n = s.read(&mut req).unwrap();
            assert!(String::from_utf8_lossy(&req[..n]).starts_with("GET /netftapi2.xml "));
            s.write_all(b"HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\n\r\n<netft><cfgcpf>1000000</cfgcpf><cfgcpt>2000</cfgcpt></netft>")
                .unwrap();
        });
        let cal = fetch_calibration(addr, Duration::from_secs(10)).unwrap();
        server.join().unwrap();
        assert_eq!(cal, Calibration::new(1e6, 2000.0).unwrap());
        // Nothing listening: an error, not a hang.
        let closed = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
        assert!(fetch_calibration(closed, Duration::from_secs(2)).is_err());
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
