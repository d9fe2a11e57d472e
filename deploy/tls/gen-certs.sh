#!/usr/bin/env bash
# Generates throwaway TLS material for a MATE deployment: a CA, one certificate per router
# (CN and DNS name = the router's name) and one client certificate per identity, with common
# names exactly as in the assignment, so the routers' access control (`mate acl`) matches them.
#
#   deploy/tls/gen-certs.sh [OUT_DIR] [CN ...]
#
# OUT_DIR defaults to deploy/tls/out (gitignored: secrets are never committed). Without CNs, the
# names of deploy/config/assignment.toml are used. Keys are unencrypted and the CA key is kept
# only to allow re-running; regenerate for every test run, never reuse in production.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/out}"
shift || true
names=("$@")
if [[ ${#names[@]} -eq 0 ]]; then
  # Every common name in the assignment: `cn = "…"` lines, services, renderer.
  assignment="$here/../config/assignment.toml"
  mapfile -t names < <(grep -oE '(cn|renderer) *= *"[A-Za-z0-9-]+"' "$assignment" | sed -E 's/.*"(.*)"/\1/'
    sed -n 's/^services *= *\[\(.*\)\]/\1/p' "$assignment" | tr ',' '\n' | tr -d ' "' | grep .)
fi
mkdir -p "$out"
chmod 700 "$out"
cd "$out"
days=7
if [[ ! -s ca.key ]]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days "$days" \
    -subj "/CN=mate-throwaway-ca" -keyout ca.key -out ca.crt 2>/dev/null
fi
for cn in "${names[@]}"; do
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -subj "/CN=$cn" -keyout "$cn.key" -out "$cn.csr" 2>/dev/null
  # Routers are dialled by name: the DNS SAN must equal the name in `tls/<name>:7447`.
  printf 'subjectAltName=DNS:%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$cn" >"$cn.ext"
  openssl x509 -req -in "$cn.csr" -CA ca.crt -CAkey ca.key -CAcreateserial -days "$days" \
    -extfile "$cn.ext" -out "$cn.crt" 2>/dev/null
  rm -f "$cn.csr" "$cn.ext"
done
# Containers run as root but the files may be mounted into other users' processes.
chmod 644 ./*.crt ./*.key
printf '%s\n' "${names[@]}" >names.txt
echo "$out: CA + ${#names[@]} certificates (${names[*]})"
