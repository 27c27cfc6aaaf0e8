# Multi-stage build of the one `phri` binary (server, bridge, launcher) and the dashboard.
#   docker compose build        (docker-compose.yml uses this file)
FROM node:20-bookworm AS dashboard
WORKDIR /src/dashboard
COPY dashboard/package.json dashboard/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY dashboard/ ./
RUN npm run build

FROM rust:1.88-bookworm AS build
WORKDIR /src
COPY . .
# The Node stage's dashboard, embedded by server/build.rs as it is (this image has no npm).
COPY --from=dashboard /src/dashboard/dist dashboard/dist
ENV PHRI_DASHBOARD_BUILD=0
RUN cargo build --release --locked -p phri

FROM debian:bookworm-slim
# /srv/phri/zenoh belongs to the user, so a named volume mounted there (the secured Zenoh
# profile of docker-compose.yml) is theirs to write once and read.
RUN useradd --system --home /data phri && mkdir -p /data /srv/phri/zenoh \
    && chown phri /data /srv/phri/zenoh
COPY --from=build /src/target/release/phri /usr/local/bin/phri
COPY config /srv/phri/config
WORKDIR /srv/phri
USER phri
ENTRYPOINT ["phri"]
CMD ["server", "--config", "config/compose/server.toml"]
