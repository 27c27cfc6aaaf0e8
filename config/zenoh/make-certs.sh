#!/usr/bin/env bash
# Makes a CA and a router certificate for the secured profile: config/zenoh/certs/.
#   config/zenoh/make-certs.sh [router-host-name]      (default localhost)
# The bridge and viewers check the router's name: use the name they connect to.
set -euo pipefail
host=${1:-localhost}
dir=${CERTS_DIR:-"$(dirname "$0")/certs"}
mkdir -p "$dir" && cd "$dir"
openssl req -x509 -newkey rsa:2048 -nodes -days 825 -subj "/CN=phri CA" -keyout ca-key.pem -out ca.pem 2>/dev/null
openssl req -newkey rsa:2048 -nodes -subj "/CN=$host" -keyout router-key.pem -out router.csr 2>/dev/null
printf 'subjectAltName=DNS:%s,DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth\n' "$host" > ext.cnf
openssl x509 -req -in router.csr -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 825 -extfile ext.cnf -out router.pem 2>/dev/null
rm -f router.csr ext.cnf ca.srl
chmod 600 ca-key.pem router-key.pem
echo "certificates in $dir: ca.pem (give to bridges and viewers), router.pem and router-key.pem (the server's)"
