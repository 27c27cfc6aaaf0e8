# A real deployment: Zenoh's own router, the server, and a bridge next to the robot.
#   PHRI_TOKEN=$(openssl rand -hex 24) docker compose up --build
# The bridge uses the host's network (FRI is UDP from the KRC on port 49938) and real-time
# scheduling; run it on the robot PC and point its config at the router (docs/deployment.md).
services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "7447:7447"
    restart: unless-stopped

  server:
    build: .
    command: ["server", "--config", "/etc/phri/compose/server.toml"]
    environment:
      PHRI_TOKEN: ${PHRI_TOKEN:?set PHRI_TOKEN to the API token, 16 characters or more}
    ports:
      - "8080:8080"
    volumes:
      - phri-data:/data
      - ./config:/etc/phri:ro
    depends_on:
      - zenohd
    restart: unless-stopped

  bridge:
    build: .
    command: ["bridge", "--config", "/etc/phri/compose/bridge.toml"]
    network_mode: host
    cap_add:
      - SYS_NICE
      - IPC_LOCK
    ulimits:
      rtprio: 99
      memlock: -1
    volumes:
      - ./config:/etc/phri:ro
    depends_on:
      - zenohd
    restart: unless-stopped

volumes:
  phri-data: {}
