#!/usr/bin/env bash
# A private CA and a router certificate for Zenoh TLS links.
#   bash deploy/make-certs.sh ROUTER_HOSTNAME [OUT_DIR]   (default OUT_DIR: deploy/certs)
# Clients trust OUT_DIR/ca.crt (client-tls.json5); the router presents
# OUT_DIR/router.crt + router.key (router-tls.json5). Keep the keys off git.
set -euo pipefail
host="${1:?usage: make-certs.sh ROUTER_HOSTNAME [OUT_DIR]}"
out="${2:-deploy/certs}"
mkdir -p "$out"
openssl req -x509 -newkey rsa:2048 -nodes -days 825 -subj "/CN=curiosity-mapper CA" \
    -keyout "$out/ca.key" -out "$out/ca.crt" 2>/dev/null
openssl req -newkey rsa:2048 -nodes -subj "/CN=$host" \
    -keyout "$out/router.key" -out "$out/router.csr" 2>/dev/null
printf "subjectAltName=DNS:%s,IP:127.0.0.1\n" "$host" > "$out/san.ext"
openssl x509 -req -in "$out/router.csr" -CA "$out/ca.crt" -CAkey "$out/ca.key" \
    -CAcreateserial -days 825 -extfile "$out/san.ext" -out "$out/router.crt" 2>/dev/null
rm -f "$out/router.csr" "$out/san.ext"
chmod 600 "$out"/*.key
echo "wrote $out/ca.crt, $out/router.crt, $out/router.key"
