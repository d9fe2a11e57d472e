#!/usr/bin/env bash
# Generates throwaway TLS material for a MATE deployment: a CA, one certificate per router
# (CN and DNS name = the router's name) and one client certificate per identity, with common
# names exactly as in the assignment, so the routers' access control (`mate acl`) matches them.
#
#   deploy/tls/gen-certs.sh [OUT_DIR] [CN ...]
#
# OUT_DIR (default deploy/tls/out, gitignored: secrets are never committed) receives what the
# hosts get: `ca.crt` and, per identity, `{cn}.crt` and `{cn}.key` (mode 600); each container or
# pod mounts only its own key and certificate and the CA certificate (deploy/compose.yaml,
# deploy/k8s/). The CA's private key never goes there: it stays in CA_DIR (`MATE_CA_DIR`,
# default `OUT_DIR.ca`, mode 700, the key 600), which nothing mounts; it is kept only to add
# certificates on a re-run. Without CNs, the names of deploy/config/assignment.toml are used.
# Keys are unencrypted: regenerate for every test run, never reuse in production.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/out}"
out="${out%/}"
shift || true
ca="${MATE_CA_DIR:-$out.ca}"
names=("$@")
if [[ ${#names[@]} -eq 0 ]]; then
  # Every common name in the assignment: `cn = "…"` lines, services, renderer.
  assignment="$here/../config/assignment.toml"
  mapfile -t names < <(grep -oE '(cn|renderer) *= *"[A-Za-z0-9-]+"' "$assignment" | sed -E 's/.*"(.*)"/\1/'
    sed -n 's/^services *= *\[\(.*\)\]/\1/p' "$assignment" | tr ',' '\n' | tr -d ' "' | grep .)
fi
# Nothing written here is readable by other users, even for a moment; certificates are opened up
# below.
umask 077
mkdir -p "$out" "$ca"
chmod 700 "$out" "$ca"
# An output folder of an earlier version held the CA key beside the certificates: move it out.
if [[ -e "$out/ca.key" ]]; then
  if [[ ! -s "$ca/ca.key" && -s "$out/ca.crt" ]]; then
    mv "$out/ca.key" "$ca/ca.key"
    cp "$out/ca.crt" "$ca/ca.crt"
  else
    rm -f "$out/ca.key"
  fi
  rm -f "$out/ca.srl"
fi
days=7
if [[ ! -s "$ca/ca.key" ]]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days "$days" \
    -subj "/CN=mate-throwaway-ca" -keyout "$ca/ca.key" -out "$ca/ca.crt" 2>/dev/null
fi
cp "$ca/ca.crt" "$out/ca.crt"
for cn in "${names[@]}"; do
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -subj "/CN=$cn" -keyout "$out/$cn.key" -out "$ca/$cn.csr" 2>/dev/null
  # Routers are dialled by name: the DNS SAN must equal the name in `tls/<name>:7447`.
  printf 'subjectAltName=DNS:%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$cn" >"$ca/$cn.ext"
  openssl x509 -req -in "$ca/$cn.csr" -CA "$ca/ca.crt" -CAkey "$ca/ca.key" \
    -CAserial "$ca/ca.srl" -CAcreateserial -days "$days" \
    -extfile "$ca/$cn.ext" -out "$out/$cn.crt" 2>/dev/null
  rm -f "$ca/$cn.csr" "$ca/$cn.ext"
done
# Private keys: the owner only (containers run as root and read them through read-only bind
# mounts; Kubernetes mounts them from per-identity secrets with mode 0400). Certificates are
# public.
chmod 600 "$ca/ca.key" "$out"/*.key
chmod 644 "$ca/ca.crt" "$out"/*.crt
printf '%s\n' "${names[@]}" >"$out/names.txt"
chmod 644 "$out/names.txt"
echo "$out: CA certificate + ${#names[@]} certificates (${names[*]}); CA key in $ca"
