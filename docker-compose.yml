# A real deployment on one machine: Zenoh's own router, the server, and a bridge next to the
# robot, all on the host's network (FRI is UDP from the KRC on port 49938).
#   PHRI_TOKEN=$(openssl rand -hex 24) docker compose up --build
# Access to Zenoh is control of the robot: the `zenoh-init` service generates the secured
# profile (a CA, TLS certificates, one password per identity, access control) once, each
# identity's files into a volume of its own (`phri zenoh init --split`), and every other
# service mounts only its own: the router its key and dictionary, the server its Zenoh
# identity and its HTTPS certificate and key, the bridge its identity; each of them the CA's
# certificate, none the CA's key, which stays in `zenoh-ca` (docs/deployment.md). Nothing here
# holds a password. Every service runs as the image's user `phri` (uid 10001) with a
# read-only root filesystem.
services:
  zenoh-init:
    build: .
    command: ["zenoh", "init", "/srv/out", "--split", "--robot", "lwr", "--mounted-at", "/srv/phri/zenoh", "--keep"]
    read_only: true
    volumes:
      - zenoh-ca:/srv/out/ca
      - zenoh-router:/srv/out/router
      - zenoh-server:/srv/out/server
      - zenoh-bridge-lwr:/srv/out/bridge-lwr
      - zenoh-clients-viewer:/srv/out/viewer
      - zenoh-clients-operator-lwr:/srv/out/operator-lwr
    restart: "no"

  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/srv/phri/zenoh/router.json5"]
    network_mode: host
    # The profile's files are the user phri's, mode 0600.
    user: "10001:10001"
    read_only: true
    tmpfs:
      - /tmp
    volumes:
      - zenoh-router:/srv/phri/zenoh:ro
    depends_on:
      zenoh-init:
        condition: service_completed_successfully
    restart: unless-stopped

  server:
    build: .
    command: ["server", "--config", "config/compose/server.toml"]
    network_mode: host
    read_only: true
    tmpfs:
      - /tmp
    environment:
      PHRI_TOKEN: ${PHRI_TOKEN:?set PHRI_TOKEN to the API token, 16 characters or more}
    volumes:
      - phri-data:/data
      - zenoh-server:/srv/phri/zenoh:ro
    depends_on:
      - zenohd
    restart: unless-stopped

  bridge:
    build: .
    command: ["bridge", "--config", "config/compose/bridge.toml"]
    network_mode: host
    read_only: true
    tmpfs:
      - /tmp
    # Real-time priority and locked memory for a non-root user: the limits allow them, no
    # capability needed.
    ulimits:
      rtprio: 99
      memlock: -1
    volumes:
      - bridge-data:/data
      - zenoh-bridge-lwr:/srv/phri/zenoh:ro
    depends_on:
      - zenohd
    restart: unless-stopped

volumes:
  phri-data: {}
  bridge-data: {}
  zenoh-ca: {}
  zenoh-router: {}
  zenoh-server: {}
  zenoh-bridge-lwr: {}
  zenoh-clients-viewer: {}
  zenoh-clients-operator-lwr: {}
