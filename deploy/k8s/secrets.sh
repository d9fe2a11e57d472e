#!/usr/bin/env bash
# Creates (or replaces) one Kubernetes secret per identity the manifests run, each holding only
# that identity's private key and certificate, the CA certificate and its Zenoh config:
#
#   deploy/k8s/secrets.sh [TLS_DIR]        # TLS_DIR: gen-certs.sh + `mate acl` output (deploy/tls/out)
#
# No secret holds another identity's key, and the CA's private key is not in TLS_DIR at all
# (gen-certs.sh keeps it in TLS_DIR.ca). Pods mount their secret read-only with mode 0400 and
# list the four files they expect (`items`), so a secret made by hand with more in it still
# mounts no more. KUBECTL overrides the command (e.g. `KUBECTL="kubectl -n mate"`).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dir="${1:-$here/../tls/out}"
kubectl=(${KUBECTL:-kubectl})
# identity → its Zenoh config, as the manifests name them.
declare -A config=(
  [router-core]=router-core.json5
  [authority]=client-authority.json5
  [recorder]=client-recorder.json5
  [eais-worker]=client-eais-worker.json5
  [renderer]=client-renderer.json5
)
for id in "${!config[@]}"; do
  files=(ca.crt "$id.crt" "$id.key" "${config[$id]}")
  args=()
  for f in "${files[@]}"; do
    [[ -s "$dir/$f" ]] || { echo "secrets.sh: $dir/$f is missing (gen-certs.sh, then mate acl)" >&2; exit 1; }
    args+=("--from-file=$f=$dir/$f")
  done
  "${kubectl[@]}" create secret generic "mate-tls-$id" "${args[@]}" --dry-run=client -o yaml \
    | "${kubectl[@]}" apply -f -
done
