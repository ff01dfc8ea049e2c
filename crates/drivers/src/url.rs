//! Device URLs, as the command line and the runtime name devices.

use std::fmt;

/// Where a device is and which protocol it speaks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceUrl {
    /// KUKA RSI: we listen on this address; the controller sends to it. `?peer=IP` names the
    /// controller: datagrams from any other address are ignored.
    KukaRsi {
        listen: String,
        peer: Option<std::net::IpAddr>,
    },
    /// Mitsubishi MELFA MXT: the controller's address we send to.
    Melfa { robot: String },
    /// NDI Combined API over TCP (Vega, port 8765).
    NdiTcp { host: String },
    /// NDI Combined API over a serial line, with the baud rate to switch to after COMM.
    NdiSerial { device: String, baud: u32 },
    /// ART DTrack: we listen on this address for its UDP frames. `?peer=IP` names the tracker's
    /// computer: datagrams from any other address are ignored.
    Dtrack {
        listen: String,
        peer: Option<std::net::IpAddr>,
    },
}

/// Why a URL is not a device.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UrlError {
    #[error(
        "{0:?}: expected SCHEME://ADDRESS with a scheme of kuka-rsi, melfa, ndi-tcp, ndi-serial, dtrack"
    )]
    Scheme(String),
    #[error("{0:?}: the address must be HOST:PORT")]
    Address(String),
    #[error("{0:?}: baud must be a number (e.g. ?baud=115200)")]
    Baud(String),
    #[error("{0:?}: the device's address must be an IP address (e.g. ?peer=192.168.1.2)")]
    Peer(String),
}

/// `HOST:PORT` of a device we connect to (port 1 or more).
fn host_port(url: &str, rest: &str) -> Result<String, UrlError> {
    match rest.rsplit_once(':') {
        Some((h, p)) if !h.is_empty() && p.parse::<u16>().is_ok_and(|p| p > 0) => {
            Ok(rest.to_string())
        }
        _ => Err(UrlError::Address(url.to_string())),
    }
}

/// `HOST:PORT` we listen on: port 0 takes a free one.
fn listen_port(url: &str, rest: &str) -> Result<String, UrlError> {
    match rest.rsplit_once(':') {
        Some((h, p)) if !h.is_empty() && p.parse::<u16>().is_ok() => Ok(rest.to_string()),
        _ => Err(UrlError::Address(url.to_string())),
    }
}

/// `LISTEN:PORT[?peer=IP]`: where we listen, and the one address we take datagrams from.
fn listen_and_peer(url: &str, rest: &str) -> Result<(String, Option<std::net::IpAddr>), UrlError> {
    let (address, query) = rest.split_once('?').unwrap_or((rest, ""));
    let peer = match query.strip_prefix("peer=") {
        Some(ip) => Some(ip.parse().map_err(|_| UrlError::Peer(url.to_string()))?),
        None if query.is_empty() => None,
        None => return Err(UrlError::Peer(url.to_string())),
    };
    Ok((listen_port(url, address)?, peer))
}

impl DeviceUrl {
    pub fn parse(url: &str) -> Result<Self, UrlError> {
        let (scheme, rest) = url
            .split_once("://")
            .ok_or_else(|| UrlError::Scheme(url.to_string()))?;
        match scheme {
            "kuka-rsi" => {
                let (listen, peer) = listen_and_peer(url, rest)?;
                Ok(Self::KukaRsi { listen, peer })
            }
            "melfa" => Ok(Self::Melfa {
                robot: host_port(url, rest)?,
            }),
            "ndi-tcp" => Ok(Self::NdiTcp {
                host: host_port(url, rest)?,
            }),
            "dtrack" => {
                let (listen, peer) = listen_and_peer(url, rest)?;
                Ok(Self::Dtrack { listen, peer })
            }
            "ndi-serial" => {
                let (device, query) = rest.split_once('?').unwrap_or((rest, ""));
                if device.is_empty() {
                    return Err(UrlError::Address(url.to_string()));
                }
                let baud = match query.strip_prefix("baud=") {
                    Some(b) => b.parse().map_err(|_| UrlError::Baud(url.to_string()))?,
                    None if query.is_empty() => 115_200,
                    None => return Err(UrlError::Baud(url.to_string())),
                };
                Ok(Self::NdiSerial {
                    device: device.to_string(),
                    baud,
                })
            }
            _ => Err(UrlError::Scheme(url.to_string())),
        }
    }
}

impl fmt::Display for DeviceUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::KukaRsi { listen, peer } => match peer {
                Some(p) => write!(f, "kuka-rsi://{listen}?peer={p}"),
                None => write!(f, "kuka-rsi://{listen}"),
            },
            Self::Melfa { robot } => write!(f, "melfa://{robot}"),
            Self::NdiTcp { host } => write!(f, "ndi-tcp://{host}"),
            Self::NdiSerial { device, baud } => write!(f, "ndi-serial://{device}?baud={baud}"),
            Self::Dtrack { listen, peer } => match peer {
                Some(p) => write!(f, "dtrack://{listen}?peer={p}"),
                None => write!(f, "dtrack://{listen}"),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_round_trip_and_bad_ones_say_why() {
        for u in [
            "kuka-rsi://0.0.0.0:49152",
            "melfa://192.168.0.20:10000",
            "ndi-tcp://127.0.0.1:8765",
            "ndi-serial:///dev/ttyUSB0?baud=921600",
            "dtrack://127.0.0.1:5000",
        ] {
            assert_eq!(DeviceUrl::parse(u).unwrap().to_string(), u);
        }
        assert_eq!(
            DeviceUrl::parse("ndi-serial:///dev/ttyS0").unwrap(),
            DeviceUrl::NdiSerial {
                device: "/dev/ttyS0".into(),
                baud: 115_200
            }
        );
        assert!(matches!(
            DeviceUrl::parse("http://x:1"),
            Err(UrlError::Scheme(_))
        ));
        assert!(matches!(
            DeviceUrl::parse("melfa://robot"),
            Err(UrlError::Address(_))
        ));
        assert!(matches!(
            DeviceUrl::parse("dtrack://:5000"),
            Err(UrlError::Address(_))
        ));
        assert!(matches!(
            DeviceUrl::parse("melfa://10.0.0.1:0"),
            Err(UrlError::Address(_))
        ));
        assert_eq!(
            DeviceUrl::parse("kuka-rsi://127.0.0.1:0").unwrap(),
            DeviceUrl::KukaRsi {
                listen: "127.0.0.1:0".into(),
                peer: None,
            },
            "a listening port of 0 takes a free one"
        );
        let u = DeviceUrl::parse("kuka-rsi://0.0.0.0:49152?peer=192.168.1.2").unwrap();
        assert_eq!(
            u,
            DeviceUrl::KukaRsi {
                listen: "0.0.0.0:49152".into(),
                peer: Some("192.168.1.2".parse().unwrap()),
            }
        );
        assert_eq!(u.to_string(), "kuka-rsi://0.0.0.0:49152?peer=192.168.1.2");
        assert!(matches!(
            DeviceUrl::parse("kuka-rsi://0.0.0.0:49152?peer=robot"),
            Err(UrlError::Peer(_))
        ));
        let u = DeviceUrl::parse("dtrack://10.0.0.1:5000?peer=10.0.0.2").unwrap();
        assert_eq!(u.to_string(), "dtrack://10.0.0.1:5000?peer=10.0.0.2");
        assert!(matches!(
            DeviceUrl::parse("dtrack://10.0.0.1:5000?from=10.0.0.2"),
            Err(UrlError::Peer(_))
        ));
        assert!(matches!(
            DeviceUrl::parse("ndi-serial:///dev/ttyS0?baud=fast"),
            Err(UrlError::Baud(_))
        ));
    }
}
