//! The byte transports: UDP (listening or sending) and a serial port, each read with a short
//! timeout so the I/O thread's loop keeps its timing.
use std::io::{self, Read, Write};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use serialport::SerialPort;

use crate::config::Connection;

/// A lost serial device is reopened this often.
pub const SERIAL_REOPEN_INTERVAL: Duration = Duration::from_secs(1);

/// The transport could not be opened; the message names the connection.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A UDP socket could not be bound.
    #[error("mavlink {connection}: cannot bind UDP socket {addr}: {source}")]
    Bind {
        /// The connection string.
        connection: String,
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: io::Error,
    },
    /// The serial device could not be opened.
    #[error("mavlink {connection}: cannot open serial device: {source}")]
    Serial {
        /// The connection string.
        connection: String,
        /// Why.
        source: serialport::Error,
    },
}

/// One open link to the autopilot.
pub enum Transport {
    /// A UDP socket.
    Udp {
        /// The socket (with a read timeout).
        socket: UdpSocket,
        /// Where datagrams go: fixed for `udpout`, the latest sender for `udpin`.
        peer: Option<SocketAddr>,
        /// `udpout`: the peer never changes.
        fixed_peer: bool,
    },
    /// A serial port, `None` while lost.
    Serial {
        /// The port.
        port: Option<Box<dyn SerialPort>>,
        /// Device path.
        path: String,
        /// Bits per second.
        baud: u32,
        /// Read timeout.
        timeout: Duration,
        /// When to try to reopen a lost port.
        reopen_at: Instant,
    },
}

impl std::fmt::Debug for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Transport::Udp { socket, peer, .. } => {
                write!(f, "Udp({:?} → {peer:?})", socket.local_addr().ok())
            }
            Transport::Serial { path, baud, port, .. } => {
                write!(f, "Serial({path} @ {baud}, open: {})", port.is_some())
            }
        }
    }
}

fn open_serial(path: &str, baud: u32, timeout: Duration) -> Result<Box<dyn SerialPort>, serialport::Error> {
    serialport::new(path, baud)
        .timeout(timeout)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .open()
}

impl Transport {
    /// Open `connection`; reads wait at most `read_timeout`.
    pub fn open(connection: &Connection, read_timeout: Duration) -> Result<Self, TransportError> {
        let name = connection.to_string();
        match connection {
            Connection::UdpIn(addr) | Connection::UdpOut(addr) => {
                let fixed_peer = matches!(connection, Connection::UdpOut(_));
                let local: SocketAddr = if fixed_peer {
                    if addr.is_ipv4() { "0.0.0.0:0".parse().unwrap() } else { "[::]:0".parse().unwrap() }
                } else {
                    *addr
                };
                let bind_err =
                    |source| TransportError::Bind { connection: name.clone(), addr: local, source };
                let socket = UdpSocket::bind(local).map_err(bind_err)?;
                socket.set_read_timeout(Some(read_timeout)).map_err(bind_err)?;
                Ok(Transport::Udp { socket, peer: fixed_peer.then_some(*addr), fixed_peer })
            }
            Connection::Serial { path, baud } => {
                let port = open_serial(path, *baud, read_timeout)
                    .map_err(|source| TransportError::Serial { connection: name, source })?;
                Ok(Transport::Serial {
                    port: Some(port),
                    path: path.clone(),
                    baud: *baud,
                    timeout: read_timeout,
                    reopen_at: Instant::now(),
                })
            }
        }
    }

    /// Whether each read is one whole datagram (UDP) rather than a cut of a byte stream.
    pub fn is_datagram(&self) -> bool {
        matches!(self, Transport::Udp { .. })
    }

    /// The local UDP address (tests bind port 0 and ask).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match self {
            Transport::Udp { socket, .. } => socket.local_addr().ok(),
            Transport::Serial { .. } => None,
        }
    }

    /// Read what has arrived into `buf`, waiting at most the read timeout; `Ok(0)` when
    /// nothing came. A serial error closes the port (it is reopened every
    /// [`SERIAL_REOPEN_INTERVAL`]) and is returned once.
    pub fn recv(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Transport::Udp { socket, peer, fixed_peer } => match socket.recv_from(buf) {
                Ok((n, from)) => {
                    if !*fixed_peer {
                        *peer = Some(from);
                    }
                    Ok(n)
                }
                Err(e) if is_timeout(&e) => Ok(0),
                // Linux reports an ICMP "port unreachable" of an earlier send on the next read.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(0),
                Err(e) => Err(e),
            },
            Transport::Serial { port, path, baud, timeout, reopen_at } => {
                let Some(p) = port.as_mut() else {
                    if Instant::now() >= *reopen_at {
                        *reopen_at = Instant::now() + SERIAL_REOPEN_INTERVAL;
                        match open_serial(path, *baud, *timeout) {
                            Ok(p) => {
                                log::info!(target: "ehc_mavlink", "serial device {path} reopened");
                                *port = Some(p);
                            }
                            Err(e) => log::debug!(target: "ehc_mavlink", "serial device {path}: {e}"),
                        }
                    } else {
                        std::thread::sleep(*timeout);
                    }
                    return Ok(0);
                };
                match p.read(buf) {
                    Ok(0) => Err(self.lose(io::Error::new(io::ErrorKind::UnexpectedEof, "device hung up"))),
                    Ok(n) => Ok(n),
                    Err(e) if is_timeout(&e) => Ok(0),
                    Err(e) => Err(self.lose(e)),
                }
            }
        }
    }

    fn lose(&mut self, e: io::Error) -> io::Error {
        if let Transport::Serial { port, path, reopen_at, .. } = self {
            log::error!(target: "ehc_mavlink", "serial device {path}: {e}; reopening it every {SERIAL_REOPEN_INTERVAL:?}");
            *port = None;
            *reopen_at = Instant::now() + SERIAL_REOPEN_INTERVAL;
        }
        e
    }

    /// Send one frame. `Ok(false)` when there is nowhere to send it yet (`udpin` before the
    /// autopilot spoke, a lost serial port).
    pub fn send(&mut self, bytes: &[u8]) -> io::Result<bool> {
        match self {
            Transport::Udp { socket, peer, .. } => match peer {
                Some(addr) => match socket.send_to(bytes, *addr) {
                    Ok(_) => Ok(true),
                    Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(false),
                    Err(e) => Err(e),
                },
                None => Ok(false),
            },
            Transport::Serial { port, .. } => {
                let Some(p) = port.as_mut() else { return Ok(false) };
                match p.write_all(bytes) {
                    Ok(()) => Ok(true),
                    Err(e) if is_timeout(&e) => Err(e),
                    Err(e) => Err(self.lose(e)),
                }
            }
        }
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted)
}
