//! The ATI Net F/T (or Axia) force/torque sensor: its RDT protocol, its calibration, the gateway that
//! streams it onto the rig's wrench service (`acquire netft`) and the tare a running gateway takes
//! on command (`acquire tare`).
//!
//! * [`rdt`]: the UDP requests, records and datagrams.
//! * [`calibration`]: counts per N and N·m, given or read from the sensor's `netftapi2.xml`.
//! * [`gateway`]: [`run_gateway`], the sensor's stream onto the wrench service.
//! * [`tare`]: the bias a gateway takes and subtracts.
//! * [`control`]: the gateway's control service, and [`tare()`], the client that asks it to tare.

pub mod calibration;
pub mod control;
pub mod gateway;
pub mod rdt;
pub mod tare;

pub use calibration::{Calibration, CalibrationSource, fetch_calibration, parse_netftapi2};
pub use control::{TareOptions, TareReport, tare};
pub use gateway::{Backoff, NetFtOptions, NetFtReport, NetFtStats, resolve_host, run_gateway};
pub use rdt::{
    Command, DatagramError, RDT_HEADER, RDT_PORT, RECORD_BYTES, REQUEST_BYTES, RdtRecord, decode_request,
    encode_request, parse_datagram, serial_step,
};
pub use tare::{Bias, TareResult};
