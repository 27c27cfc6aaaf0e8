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
# The user phri (uid 10001, which docker-compose.yml names for zenohd) owns the mount points,
# so a named volume mounted there starts as theirs: /data, the profile's place
# /srv/phri/zenoh, and zenoh-init's /srv/out/<identity> (docker-compose.yml).
RUN useradd --system --uid 10001 --home /data phri \
    && mkdir -p /data /srv/phri/zenoh /srv/out/ca /srv/out/router /srv/out/server \
       /srv/out/bridge-lwr /srv/out/viewer /srv/out/operator-lwr \
    && chown -R phri /data /srv/phri/zenoh /srv/out
COPY --from=build /src/target/release/phri /usr/local/bin/phri
COPY config /srv/phri/config
WORKDIR /srv/phri
USER phri
ENTRYPOINT ["phri"]
CMD ["server", "--config", "config/compose/server.toml"]
