//! `phri zenoh init DIR`: the secured Zenoh profile, generated: a CA, the router's TLS
//! certificate, one identity (user and random password) per process, and the access control
//! that binds each identity to what it may do (docs/deployment.md).
//!
//! Nothing of it ships: every profile has its own CA and passwords, and every file is written
//! with mode 0600 in a directory of mode 0700.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use contract::RobotId;
use contract::key::{Topic, select};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{Value, json};

use super::CliError;

#[derive(Debug, Subcommand)]
pub(super) enum ZenohCommand {
    /// Generate the secured profile (TLS, per-identity passwords, access control) in DIR.
    Init(InitArgs),
    /// Run a standalone Zenoh router from a configuration file, as `zenohd -c FILE` does
    /// (the same zenoh release and transports; no plugins), until SIGINT or SIGTERM.
    Router(RouterArgs),
}

#[derive(Debug, Args)]
pub(super) struct RouterArgs {
    /// The router's configuration (JSON5), e.g. a profile's router.json5.
    #[arg(short, long)]
    config: PathBuf,
}

#[derive(Debug, Args)]
pub(super) struct InitArgs {
    /// Directory to write the profile to (created, mode 0700).
    dir: PathBuf,
    /// A name the router is reached by (repeatable): in its certificate, and the first one
    /// is what the generated client files connect to. `localhost`, 127.0.0.1 and ::1 are
    /// always in the certificate.
    #[arg(long = "host")]
    hosts: Vec<String>,
    /// A robot id to make a bridge identity for (repeatable; default `lwr`). Each bridge may
    /// publish and answer only under `phri/<robot>/**`.
    #[arg(long = "robot")]
    robots: Vec<String>,
    /// The router's port (UDP for QUIC, TCP for TLS).
    #[arg(long, default_value_t = 7447)]
    port: u16,
    /// The encrypted transport: `quic` (TLS 1.3 inside QUIC, on UDP) or `tls` (over TCP).
    /// Default quic: zenoh 1.10.2's TLS link reads and writes one rustls connection from two
    /// tasks at once (eclipse-zenoh/zenoh#2557), which under bursts of queries breaks the link
    /// ("handshake not complete" on its TX task) and re-opens it, losing what was in flight;
    /// its QUIC link does not (docs/deployment.md).
    #[arg(long, default_value = "quic", value_parser = ["quic", "tls"])]
    transport: String,
    /// The address the router listens on.
    #[arg(long, default_value = "0.0.0.0")]
    listen: String,
    /// Where the processes will find DIR (a container's mount point, say); the files name
    /// their certificates and dictionary under it. Default: DIR, made absolute.
    #[arg(long)]
    mounted_at: Option<PathBuf>,
    /// Replace a profile already in DIR (every bridge and viewer then needs the new files).
    #[arg(long, conflicts_with = "keep")]
    force: bool,
    /// Keep a profile already in DIR and succeed (what docker-compose's zenoh-init runs at
    /// every start).
    #[arg(long)]
    keep: bool,
    /// Write each identity's files to a directory of its own (`DIR/router`, `DIR/server`,
    /// `DIR/bridge-<robot>`, `DIR/viewer`, `DIR/operator-<robot>`, and the CA's key alone in
    /// `DIR/ca`), each to be mounted where `--mounted-at` says: a process then holds only its
    /// own key and the CA's certificate (docker-compose.yml).
    #[arg(long)]
    split: bool,
}

/// Where a file of the profile goes with `--split`: the identity directories that get it.
fn owners(name: &str) -> Vec<String> {
    let base = name.trim_end_matches(".json5");
    match name {
        "ca-key.pem" => vec!["ca".into()],
        "ca.pem" => vec![], // every directory: see `init`
        "router.pem" | "router-key.pem" | "users.txt" | "router.json5" => vec!["router".into()],
        "http.pem" | "http-key.pem" | "server.json5" => vec!["server".into()],
        _ => vec![base.to_string()],
    }
}

pub(super) fn run(cmd: ZenohCommand) -> Result<(), CliError> {
    match cmd {
        ZenohCommand::Init(args) => init(args),
        ZenohCommand::Router(args) => router(&args.config),
    }
}

/// A router from `config`, in router mode unless the file names another (as zenohd does);
/// whatever else the file leaves out is zenoh's default. It serves until SIGINT or SIGTERM.
fn router(config: &Path) -> Result<(), CliError> {
    use zenoh::Wait;
    let mut c = zenoh::Config::from_file(config)
        .map_err(|e| CliError::Input(format!("{}: {e}", config.display())))?;
    if c.get_json("mode").is_ok_and(|v| v == "null") {
        c.insert_json5("mode", "\"router\"")
            .map_err(|e| CliError::Other(anyhow::anyhow!("mode: {e}")))?;
    }
    // The signals are blocked before the session's threads exist, so they inherit the mask
    // and the main thread alone takes SIGINT and SIGTERM, in sigwait.
    // SAFETY: a local, initialised signal set, used only by these calls.
    let set = unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        set
    };
    let session = zenoh::open(c)
        .wait()
        .map_err(|e| CliError::Other(anyhow::anyhow!("{}: {e}", config.display())))?;
    println!("zenoh router {} from {}", session.zid(), config.display());
    let mut signal: libc::c_int = 0;
    // SAFETY: `set` is the initialised set above; `signal` is a valid out-pointer.
    unsafe { libc::sigwait(&set, &mut signal) };
    session
        .close()
        .wait()
        .map_err(|e| CliError::Other(anyhow::anyhow!("closing the router: {e}")))?;
    Ok(())
}

/// One identity: who connects, with which password.
struct Identity {
    user: String,
    password: String,
}

fn init(args: InitArgs) -> Result<(), CliError> {
    let robots = if args.robots.is_empty() {
        vec!["lwr".to_string()]
    } else {
        args.robots.clone()
    };
    let robots: Vec<RobotId> = robots
        .iter()
        .map(|r| RobotId::new(r).map_err(|e| CliError::Input(format!("--robot {r}: {e}"))))
        .collect::<Result<_, _>>()?;
    for h in &args.hosts {
        if h.is_empty() || h.contains(['/', ' ', ':']) && h.parse::<std::net::IpAddr>().is_err() {
            return Err(CliError::Input(format!(
                "--host {h:?}: expected a host name or an IP address"
            )));
        }
    }
    let users = if args.split {
        args.dir.join("router").join("users.txt")
    } else {
        args.dir.join("users.txt")
    };
    if users.exists() && args.keep {
        println!("secured Zenoh profile in {}: kept", args.dir.display());
        return Ok(());
    }
    if users.exists() && !args.force {
        return Err(CliError::Input(format!(
            "{}: a profile is already there; --force replaces it (every bridge and viewer then \
             needs the new files)",
            args.dir.display()
        )));
    }
    let mounted = match &args.mounted_at {
        Some(m) => m.clone(),
        None => std::path::absolute(&args.dir)
            .map_err(|e| CliError::Input(format!("{}: {e}", args.dir.display())))?,
    };
    let connect_host = args.hosts.first().map_or("localhost", String::as_str);
    let files = profile(&robots, &args, &mounted, connect_host).map_err(CliError::Other)?;

    create_private_dir(&args.dir)?;
    if args.split {
        let mut dirs: Vec<String> = vec!["ca".into()];
        for (name, _) in &files {
            for d in owners(name) {
                if !dirs.contains(&d) {
                    dirs.push(d);
                }
            }
        }
        for d in &dirs {
            create_private_dir(&args.dir.join(d))?;
        }
        for (name, text) in &files {
            let to = if name == "ca.pem" {
                dirs.clone()
            } else {
                owners(name)
            };
            for d in to {
                write_private(&args.dir.join(d).join(name), text.as_bytes())?;
            }
        }
    } else {
        for (name, text) in &files {
            write_private(&args.dir.join(name), text.as_bytes())?;
        }
    }
    println!(
        "secured Zenoh profile in {} (every file mode 0600):",
        args.dir.display()
    );
    for (name, _) in &files {
        println!("  {name:<22} {}", describe(name));
    }
    println!(
        "router: {t}/{}:{}; the clients connect to {t}/{connect_host}:{}",
        args.listen,
        args.port,
        args.port,
        t = args.transport
    );
    println!(
        "use: the server's [zenoh] config_file = \"{}/router.json5\" (it is the router), each \
         bridge's = \"{}/bridge-<robot>.json5\" (docs/deployment.md)",
        mounted.display(),
        mounted.display()
    );
    Ok(())
}

fn describe(name: &str) -> &'static str {
    match name {
        "ca.pem" => "the CA certificate every client checks the router against",
        "ca-key.pem" => "the CA's key (keep it offline once the profile is made)",
        "router.pem" => "the router's certificate",
        "router-key.pem" => "the router's key",
        "http.pem" => "the server's HTTPS certificate (http.tls_certificate)",
        "http-key.pem" => "its key (http.tls_private_key)",
        "users.txt" => "the router's user:password dictionary",
        "router.json5" => "the router (the server's own session, or zenohd)",
        "server.json5" => "the server as a client of a separate router (zenohd)",
        "viewer.json5" => "a user's client: subscribe and read recordings, no commands",
        n if n.starts_with("operator-") => {
            "a remote operator's client: a viewer's rights and its robot's teleop only"
        }
        _ => "a bridge: publishes and answers only under its robot's keys",
    }
}

/// Every file of the profile, in memory: nothing is written unless all of it was made.
fn profile(
    robots: &[RobotId],
    args: &InitArgs,
    mounted: &Path,
    connect_host: &str,
) -> anyhow::Result<Vec<(String, String)>> {
    let path = |name: &str| mounted.join(name).display().to_string();

    // The CA and the router's certificate.
    let ca_key = KeyPair::generate()?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.distinguished_name
        .push(DnType::CommonName, "phri Zenoh CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    ca.not_after = rcgen::date_time_ymd(2036, 1, 1);
    let ca_cert = ca.self_signed(&ca_key)?;
    let issuer = Issuer::new(ca, &ca_key);

    let mut names: Vec<String> = vec!["localhost".into(), "127.0.0.1".into(), "::1".into()];
    for h in &args.hosts {
        if !names.contains(h) {
            names.push(h.clone());
        }
    }
    // The server's HTTPS certificate, for the same names (http.tls_certificate).
    let http_key = KeyPair::generate()?;
    let mut http = CertificateParams::new(names.clone())?;
    http.distinguished_name
        .push(DnType::CommonName, connect_host.to_string());
    http.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
    http.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    http.not_after = rcgen::date_time_ymd(2036, 1, 1);
    let http_cert = http.signed_by(&http_key, &issuer)?;
    let router_key = KeyPair::generate()?;
    let mut router = CertificateParams::new(names)?;
    router
        .distinguished_name
        .push(DnType::CommonName, connect_host.to_string());
    router.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
    router.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    router.not_after = rcgen::date_time_ymd(2036, 1, 1);
    let router_cert = router.signed_by(&router_key, &issuer)?;

    // The identities.
    let server = Identity::new("server")?;
    let viewer = Identity::new("viewer")?;
    let bridges: Vec<(RobotId, Identity)> = robots
        .iter()
        .map(|r| Ok((r.clone(), Identity::new(&format!("bridge-{r}"))?)))
        .collect::<anyhow::Result<_>>()?;
    // One operator per robot: a remote operator jogs the robot it was given, no other.
    let operators: Vec<(RobotId, Identity)> = robots
        .iter()
        .map(|r| Ok((r.clone(), Identity::new(&format!("operator-{r}"))?)))
        .collect::<anyhow::Result<_>>()?;
    let mut users = String::new();
    for id in std::iter::once(&server)
        .chain(bridges.iter().map(|(_, i)| i))
        .chain([&viewer])
        .chain(operators.iter().map(|(_, i)| i))
    {
        users.push_str(&format!("{}:{}\n", id.user, id.password));
    }

    // The router's queue towards each subscriber is what a slow subscriber fills; the
    // bridge's towards the router is what a slow router fills (contract's constant says how
    // long each lets them pause).
    let tx_queue =
        json!({ "queue": { "size": { "data": contract::zenoh_config::DATA_TX_QUEUE_BATCHES } } });
    let no_scouting = json!({ "multicast": { "enabled": false }, "gossip": { "enabled": false } });
    let router_conf = json!({
        "mode": "router",
        "listen": { "endpoints": [format!("{}/{}:{}", args.transport, host_part(&args.listen), args.port)] },
        "connect": { "endpoints": [] },
        "scouting": no_scouting,
        "transport": {
            "link": {
                "tls": {
                    "listen_certificate": path("router.pem"),
                    "listen_private_key": path("router-key.pem"),
                },
                "tx": tx_queue,
            },
            "auth": { "usrpwd": { "dictionary_file": path("users.txt") } },
        },
        "access_control": access_control(&bridges, &operators, false),
    });
    let client = |mode: &str, id: &Identity| {
        json!({
            "mode": mode,
            "connect": { "endpoints": [format!("{}/{}:{}", args.transport, host_part(connect_host), args.port)] },
            "listen": { "endpoints": [] },
            "scouting": no_scouting,
            "transport": {
                "link": { "tls": { "root_ca_certificate": path("ca.pem") }, "tx": tx_queue },
                "auth": { "usrpwd": { "user": id.user, "password": id.password } },
            },
        })
    };

    let mut files = vec![
        ("ca.pem".to_string(), ca_cert.pem()),
        ("ca-key.pem".to_string(), ca_key.serialize_pem()),
        ("router.pem".to_string(), router_cert.pem()),
        ("router-key.pem".to_string(), router_key.serialize_pem()),
        ("http.pem".to_string(), http_cert.pem()),
        ("http-key.pem".to_string(), http_key.serialize_pem()),
        ("users.txt".to_string(), users),
        (
            "router.json5".to_string(),
            json5_file(
                "The router: TLS on the listening endpoint, the dictionary's users only, and access \
                 control.\nUsed as the server's own session ([zenoh] config_file) or by zenohd \
                 (`zenohd -c`).",
                &router_conf,
            ),
        ),
        (
            "server.json5".to_string(),
            json5_file(
                "The server as a client of a separate router (zenohd): the only identity that \
                 may command the bridges.",
                &client("client", &server),
            ),
        ),
        (
            "viewer.json5".to_string(),
            json5_file(
                &format!(
                    "A user's client (Python: zenoh.Config.from_file): subscribes to {} and \
                     reads recordings; its commands are refused by the router.",
                    select::all()
                ),
                &client("client", &viewer),
            ),
        ),
    ];
    for (robot, id) in &operators {
        files.push((
            format!("operator-{robot}.json5"),
            json5_file(
                &format!(
                    "The remote operator of robot `{robot}` (examples/python/teleop.py --config): \
                     what a viewer may, and publish force samples on {} only (docs/teleop.md).",
                    robot.key(Topic::Teleop)
                ),
                &client("client", id),
            ),
        ));
    }
    for (robot, id) in &bridges {
        files.push((
            format!("bridge-{robot}.json5"),
            json5_file(
                &format!(
                    "The bridge of robot `{robot}`: publishes and answers under {} only, and \
                     takes commands only from the server.",
                    select::robot(robot)
                ),
                &client("client", id),
            ),
        ));
    }
    Ok(files)
}

/// The access control: deny by default; the server may do anything under `phri/**`; each
/// bridge may publish, declare and answer only under its own robot's keys and receives only
/// the queries addressed to them; viewers subscribe and read recordings; each robot's
/// operator may also jog that robot, and no other, and with `operators_command` (the operator
/// at the robot's own PC, `phri up`) send it commands too.
fn access_control(
    bridges: &[(RobotId, Identity)],
    operators: &[(RobotId, Identity)],
    operators_command: bool,
) -> Value {
    let all = [
        "put",
        "delete",
        "declare_subscriber",
        "query",
        "declare_queryable",
        "reply",
        "liveliness_token",
        "declare_liveliness_subscriber",
        "liveliness_query",
    ];
    // `**` matches no verbatim chunk: the advanced publisher's cache, heartbeat and token
    // (zenoh-ext, a latched topic) are under `<key>/@adv/...`, named apart.
    let ros2_keys = [
        format!("{}/**", contract::ros2::DEFAULT_DOMAIN_ID),
        format!("{}/**/@adv/**", contract::ros2::DEFAULT_DOMAIN_ID),
        "@ros2_lv/**".to_string(),
    ];
    let domain = contract::ros2::DEFAULT_DOMAIN_ID;
    // A robot's services and operator force topic (docs/ros2.md), under its namespace.
    let ros2_commands = |robot: &RobotId| -> Vec<String> {
        let ns = contract::ros2::namespace(robot);
        contract::ros2::SERVICES
            .iter()
            .chain([&contract::ros2::OPERATOR_FORCE])
            .map(|name| format!("{domain}/{}/{name}/**", ns.trim_matches('/')))
            .collect()
    };
    let all_keys = select::all();
    let mut rules = vec![
        json!({ "id": "server-commands", "messages": all, "flows": ["ingress", "egress"],
                "permission": "allow", "key_exprs": [all_keys] }),
        json!({ "id": "viewer-subscribes",
                "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
                "flows": ["ingress"], "permission": "allow", "key_exprs": [all_keys] }),
        json!({ "id": "viewer-reads-recordings", "messages": ["query"], "flows": ["ingress"],
                "permission": "allow", "key_exprs": [select::every_robots_cycles()] }),
        json!({ "id": "viewer-receives", "messages": ["put", "delete", "reply", "liveliness_token"],
                "flows": ["egress"], "permission": "allow", "key_exprs": [all_keys] }),
        // Knowing where subscribers are is what lets a bridge send its state, and an
        // operator's declared publisher its samples, at all; it reveals key expressions, not
        // data.
        json!({ "id": "publishers-learn-subscriptions",
                "messages": ["declare_subscriber", "declare_liveliness_subscriber"],
                "flows": ["egress"], "permission": "allow", "key_exprs": [all_keys] }),
        // ROS 2 (docs/ros2.md): the server publishes the robots' topics and its nodes'
        // tokens; a viewer's ROS node subscribes, receives, and declares its own node's
        // tokens (the graph `ros2 node list` reads). Nobody else publishes there.
        json!({ "id": "server-ros2", "messages": all, "flows": ["ingress", "egress"],
                "permission": "allow", "key_exprs": ros2_keys }),
        json!({ "id": "viewer-ros2-subscribes",
                "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
                "flows": ["ingress"], "permission": "allow", "key_exprs": ros2_keys }),
        json!({ "id": "viewer-ros2-receives", "messages": ["put", "liveliness_token", "reply"],
                "flows": ["egress"], "permission": "allow", "key_exprs": ros2_keys }),
        json!({ "id": "ros2-node-tokens", "messages": ["liveliness_token"], "flows": ["ingress"],
                "permission": "allow", "key_exprs": ["@ros2_lv/**"] }),
        // A latched topic's history: the query of a transient local subscription.
        json!({ "id": "viewer-ros2-history", "messages": ["query"], "flows": ["ingress"],
                "permission": "allow", "key_exprs": [format!("{domain}/*/robot_description/**"),
                                                     format!("{domain}/*/robot_description/**/@adv/**")] }),
    ];
    let mut subjects = vec![
        json!({ "id": "server", "usernames": ["server"] }),
        json!({ "id": "viewers", "usernames": ["viewer"] }),
    ];
    let mut policies = vec![
        json!({ "rules": ["server-commands", "server-ros2"], "subjects": ["server"] }),
        json!({ "rules": ["viewer-subscribes", "viewer-reads-recordings", "viewer-receives",
                          "viewer-ros2-subscribes", "viewer-ros2-receives", "ros2-node-tokens",
                          "viewer-ros2-history"],
                "subjects": ["viewers"] }),
    ];
    for (robot, id) in operators {
        // Robot `robot`'s remote operator: its force samples on that robot's `teleop` and,
        // with `ros2.commands`, its ROS node's calls of that robot's services and its force
        // stream (learning where their server is), nothing else.
        rules.push(json!({
            "id": format!("operator-{robot}-publishes-teleop"), "messages": ["put"],
            "flows": ["ingress"], "permission": "allow",
            "key_exprs": [robot.key(Topic::Teleop).to_string()],
        }));
        rules.push(json!({
            "id": format!("operator-{robot}-ros2-commands"), "messages": ["query", "put"],
            "flows": ["ingress"], "permission": "allow", "key_exprs": ros2_commands(robot),
        }));
        rules.push(json!({
            "id": format!("operator-{robot}-ros2-learns"),
            "messages": ["declare_subscriber", "declare_queryable"],
            "flows": ["egress"], "permission": "allow", "key_exprs": ros2_commands(robot),
        }));
        subjects.push(json!({ "id": format!("operator-{robot}"), "usernames": [id.user] }));
        let mut own = vec![
            json!("viewer-subscribes"),
            json!("viewer-reads-recordings"),
            json!("viewer-receives"),
            json!("publishers-learn-subscriptions"),
            json!("viewer-ros2-subscribes"),
            json!("viewer-ros2-receives"),
            json!("ros2-node-tokens"),
            json!("viewer-ros2-history"),
            json!(format!("operator-{robot}-publishes-teleop")),
            json!(format!("operator-{robot}-ros2-commands")),
            json!(format!("operator-{robot}-ros2-learns")),
        ];
        if operators_command {
            rules.push(json!({
                "id": format!("operator-{robot}-commands"), "messages": ["query"],
                "flows": ["ingress"], "permission": "allow",
                "key_exprs": [select::commands(robot)],
            }));
            own.push(json!(format!("operator-{robot}-commands")));
        }
        policies.push(json!({ "rules": own, "subjects": [format!("operator-{robot}")] }));
    }
    for (robot, id) in bridges {
        let own = select::robot(robot);
        rules.push(json!({
            "id": format!("bridge-{robot}-publishes"),
            "messages": ["put", "delete", "declare_queryable", "reply", "liveliness_token",
                         "declare_liveliness_subscriber", "liveliness_query"],
            "flows": ["ingress"], "permission": "allow", "key_exprs": [own],
        }));
        rules.push(json!({
            "id": format!("bridge-{robot}-receives-commands"),
            "messages": ["query"],
            "flows": ["egress"], "permission": "allow", "key_exprs": [own],
        }));
        let teleop = robot.key(Topic::Teleop).to_string();
        rules.push(json!({
            "id": format!("bridge-{robot}-subscribes-teleop"),
            "messages": ["declare_subscriber"],
            "flows": ["ingress"], "permission": "allow", "key_exprs": [teleop],
        }));
        rules.push(json!({
            "id": format!("bridge-{robot}-receives-teleop"),
            "messages": ["put"],
            "flows": ["egress"], "permission": "allow", "key_exprs": [teleop],
        }));
        subjects.push(json!({ "id": format!("bridge-{robot}"), "usernames": [id.user] }));
        policies.push(json!({
            "rules": [format!("bridge-{robot}-publishes"), format!("bridge-{robot}-receives-commands"),
                      format!("bridge-{robot}-subscribes-teleop"), format!("bridge-{robot}-receives-teleop"),
                      "publishers-learn-subscriptions"],
            "subjects": [format!("bridge-{robot}")],
        }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The directory of `phri up`'s own profile inside its data directory.
pub(super) const LOCAL_DIR: &str = "zenoh";

/// What [`local_profile`] made: where the router's and the bridge's files are.
pub(super) struct LocalProfile {
    /// The router's configuration: the server's own session.
    pub router: PathBuf,
    /// The bridge's.
    pub bridge: PathBuf,
    /// The directory, for the announcement.
    pub dir: PathBuf,
}

/// `phri up`'s own profile in `dir` (mode 0700, every file 0600): the secured profile's
/// identities (the server, the bridge of `robot`, a viewer, the robot's operator) and access
/// control, over plain TCP on loopback at `endpoint`: no process on this machine, another
/// user's included, sees or commands the robot through Zenoh without an identity's file.
///
/// The passwords are kept from one start to the next (`users.txt`), so a script's file stays
/// good; the configuration files are written again at every start, for `endpoint` may change.
pub(super) fn local_profile(
    dir: &Path,
    endpoint: &str,
    robot: &RobotId,
) -> Result<LocalProfile, CliError> {
    if !contract::zenoh_config::is_loopback(endpoint) {
        return Err(CliError::Input(format!(
            "{endpoint}: phri up's own profile is for loopback only"
        )));
    }
    let users_path = dir.join("users.txt");
    let known: std::collections::BTreeMap<String, String> = match fs::read_to_string(&users_path) {
        Ok(text) => text
            .lines()
            .filter_map(|l| l.split_once(':'))
            .map(|(u, p)| (u.to_string(), p.to_string()))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Default::default(),
        Err(e) => {
            return Err(CliError::Other(anyhow::anyhow!(
                "{}: {e}",
                users_path.display()
            )));
        }
    };
    let identity = |user: String| -> Result<Identity, CliError> {
        match known.get(&user) {
            Some(p) if p.len() >= 32 && p.bytes().all(|b| b.is_ascii_hexdigit()) => Ok(Identity {
                user,
                password: p.clone(),
            }),
            _ => Identity::new(&user).map_err(CliError::Other),
        }
    };
    let server = identity("server".into())?;
    let viewer = identity("viewer".into())?;
    let bridges = vec![(robot.clone(), identity(format!("bridge-{robot}"))?)];
    let operators = vec![(robot.clone(), identity(format!("operator-{robot}"))?)];
    let mut users = String::new();
    for id in [&server, &bridges[0].1, &viewer, &operators[0].1] {
        users.push_str(&format!("{}:{}\n", id.user, id.password));
    }
    let path = |name: &str| dir.join(name).display().to_string();
    let tx_queue =
        json!({ "queue": { "size": { "data": contract::zenoh_config::DATA_TX_QUEUE_BATCHES } } });
    let no_scouting = json!({ "multicast": { "enabled": false }, "gossip": { "enabled": false } });
    let router = json!({
        "mode": "router",
        "listen": { "endpoints": [endpoint] },
        "connect": { "endpoints": [] },
        "scouting": no_scouting,
        "transport": {
            "link": { "tx": tx_queue },
            "auth": { "usrpwd": { "dictionary_file": path("users.txt") } },
        },
        "access_control": access_control(&bridges, &operators, true),
    });
    let client = |id: &Identity| {
        json!({
            "mode": "client",
            "connect": { "endpoints": [endpoint] },
            "listen": { "endpoints": [] },
            "scouting": no_scouting,
            "transport": {
                "link": { "tx": tx_queue },
                "auth": { "usrpwd": { "user": id.user, "password": id.password } },
            },
        })
    };
    let files = [
        ("users.txt".to_string(), users),
        (
            "router.json5".to_string(),
            json5_file(
                &format!(
                    "phri up's router (the server's own session): plain TCP on loopback ({endpoint}), \
                     the dictionary's users only, and access control."
                ),
                &router,
            ),
        ),
        (
            "server.json5".to_string(),
            json5_file(
                "The server's identity: it may command the bridge, as the REST token may.",
                &client(&server),
            ),
        ),
        (
            format!("bridge-{robot}.json5"),
            json5_file(
                &format!(
                    "The bridge of robot `{robot}`: publishes and answers under {} only.",
                    select::robot(robot)
                ),
                &client(&bridges[0].1),
            ),
        ),
        (
            "viewer.json5".to_string(),
            json5_file(
                &format!(
                    "A script's client (Python: zenoh.Config.from_file): subscribes to {} and \
                     reads recordings; its commands are refused by the router.",
                    select::all()
                ),
                &client(&viewer),
            ),
        ),
        (
            format!("operator-{robot}.json5"),
            json5_file(
                &format!(
                    "The operator of robot `{robot}` (examples/python/teleop.py): what a viewer may, \
                     and publish force samples on {} (docs/teleop.md).",
                    robot.key(Topic::Teleop)
                ),
                &client(&operators[0].1),
            ),
        ),
    ];
    create_private_dir(dir)?;
    for (name, text) in &files {
        write_private(&dir.join(name), text.as_bytes())?;
    }
    Ok(LocalProfile {
        router: dir.join("router.json5"),
        bridge: dir.join(format!("bridge-{robot}.json5")),
        dir: dir.to_path_buf(),
    })
}

impl Identity {
    fn new(user: &str) -> anyhow::Result<Self> {
        let mut bytes = [0u8; 24];
        fs::File::open("/dev/urandom")
            .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut bytes))
            .map_err(|e| anyhow::anyhow!("/dev/urandom: {e}"))?;
        Ok(Self {
            user: user.to_string(),
            password: bytes.iter().map(|b| format!("{b:02x}")).collect(),
        })
    }
}

/// An IPv6 address in brackets, as endpoints write it.
fn host_part(host: &str) -> String {
    match host.parse::<std::net::Ipv6Addr>() {
        Ok(_) => format!("[{host}]"),
        Err(_) => host.to_string(),
    }
}

/// A JSON5 file: the comment, then the value as JSON (which JSON5 reads).
fn json5_file(comment: &str, value: &Value) -> String {
    let mut s = String::from(
        "// Generated by `phri zenoh init` or `phri up`; holds a password: keep it private.\n",
    );
    for line in comment.lines() {
        s.push_str("// ");
        s.push_str(line);
        s.push('\n');
    }
    s.push_str(&serde_json::to_string_pretty(value).unwrap_or_default());
    s.push('\n');
    s
}

fn create_private_dir(dir: &Path) -> Result<(), CliError> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .and_then(|()| fs::set_permissions(dir, fs::Permissions::from_mode(0o700)))
        .map_err(|e| CliError::Other(anyhow::anyhow!("{}: {e}", dir.display())))
}

/// Written through a temporary file of mode 0600 and renamed into place.
fn write_private(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    use std::os::unix::fs::OpenOptionsExt;
    let tmp = path.with_extension("tmp");
    let result = (|| -> std::io::Result<()> {
        let mut f = fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(|e| CliError::Other(anyhow::anyhow!("{}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(dir: &Path) -> InitArgs {
        InitArgs {
            dir: dir.to_path_buf(),
            hosts: vec![],
            robots: vec![],
            port: 7447,
            listen: "0.0.0.0".into(),
            mounted_at: None,
            transport: "quic".into(),
            force: false,
            keep: false,
            split: false,
        }
    }

    #[test]
    fn every_generated_zenoh_file_is_a_config_zenoh_reads_with_the_deep_data_queue() {
        let dir = tempfile::tempdir().unwrap();
        let robots = vec![RobotId::new("lwr").unwrap(), RobotId::new("arm2").unwrap()];
        let files = profile(&robots, &args(dir.path()), dir.path(), "localhost").unwrap();
        let confs: Vec<_> = files
            .iter()
            .filter(|(n, _)| n.ends_with(".json5"))
            .collect();
        let names: Vec<&str> = confs.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "router.json5",
                "server.json5",
                "viewer.json5",
                "operator-lwr.json5",
                "operator-arm2.json5",
                "bridge-lwr.json5",
                "bridge-arm2.json5"
            ]
        );
        for (name, text) in confs {
            // Zenoh's own parser is the oracle: what zenohd and the Python client load.
            let c = zenoh::Config::from_json5(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            let data = c.get_json("transport/link/tx/queue/size/data").unwrap();
            assert_eq!(data, "16", "{name}");
            assert!(!text.contains("  may"), "{name}: a comment broken mid-line");
        }
    }

    #[test]
    fn phri_ups_profile_keeps_its_passwords_and_follows_the_endpoint() {
        let dir = tempfile::tempdir().unwrap();
        let at = dir.path().join("zenoh");
        let lwr = RobotId::new("lwr").unwrap();
        let p = local_profile(&at, "tcp/127.0.0.1:7447", &lwr).unwrap();
        let users = fs::read_to_string(at.join("users.txt")).unwrap();
        let names: Vec<&str> = users.lines().filter_map(|l| l.split(':').next()).collect();
        assert_eq!(names, ["server", "bridge-lwr", "viewer", "operator-lwr"]);
        for name in [
            "router.json5",
            "server.json5",
            "bridge-lwr.json5",
            "viewer.json5",
            "operator-lwr.json5",
        ] {
            let text = fs::read_to_string(at.join(name)).unwrap();
            // Zenoh's own parser is the oracle, and our exposure check passes it: loopback.
            let c = zenoh::Config::from_json5(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(contract::zenoh_config::exposure(&c).is_none(), "{name}");
            assert!(text.contains("tcp/127.0.0.1:7447"), "{name}");
        }
        assert_eq!(p.router, at.join("router.json5"));
        // A second start on another port: the same passwords, the new endpoint.
        local_profile(&at, "tcp/127.0.0.1:7500", &lwr).unwrap();
        assert_eq!(fs::read_to_string(at.join("users.txt")).unwrap(), users);
        assert!(
            fs::read_to_string(at.join("viewer.json5"))
                .unwrap()
                .contains("tcp/127.0.0.1:7500")
        );
        // Off loopback it is not the profile to use.
        assert!(local_profile(&at, "tcp/0.0.0.0:7447", &lwr).is_err());
    }
}
