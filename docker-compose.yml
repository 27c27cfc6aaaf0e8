# A real deployment on one machine: Zenoh's own router, the server, and a bridge next to the
# robot, all on the host's network (FRI is UDP from the KRC on port 49938).
#   PHRI_TOKEN=$(openssl rand -hex 24) docker compose up --build
# Access to Zenoh is control of the robot: the `zenoh-init` service generates the secured
# profile (a CA, TLS certificates, one password per identity, access control) into the
# `zenoh-profile` volume once, and the router, the server and the bridge use only it
# (docs/deployment.md). Nothing here holds a password.
services:
  zenoh-init:
    build: .
    command: ["zenoh", "init", "zenoh", "--robot", "lwr", "--mounted-at", "/srv/phri/zenoh", "--keep"]
    volumes:
      - zenoh-profile:/srv/phri/zenoh
    restart: "no"

  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/srv/phri/zenoh/router.json5"]
    network_mode: host
    volumes:
      - zenoh-profile:/srv/phri/zenoh:ro
    depends_on:
      zenoh-init:
        condition: service_completed_successfully
    restart: unless-stopped

  server:
    build: .
    command: ["server", "--config", "config/compose/server.toml"]
    network_mode: host
    environment:
      PHRI_TOKEN: ${PHRI_TOKEN:?set PHRI_TOKEN to the API token, 16 characters or more}
    volumes:
      - phri-data:/data
      - zenoh-profile:/srv/phri/zenoh:ro
    depends_on:
      - zenohd
    restart: unless-stopped

  bridge:
    build: .
    command: ["bridge", "--config", "config/compose/bridge.toml"]
    network_mode: host
    cap_add:
      - SYS_NICE
      - IPC_LOCK
    ulimits:
      rtprio: 99
      memlock: -1
    volumes:
      - bridge-data:/data
      - zenoh-profile:/srv/phri/zenoh:ro
    depends_on:
      - zenohd
    restart: unless-stopped

volumes:
  phri-data: {}
  bridge-data: {}
  zenoh-profile: {}
