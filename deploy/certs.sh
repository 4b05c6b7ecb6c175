#!/usr/bin/env bash
# A lab CA and one certificate + key per host role, for Zenoh TLS with mutual authentication.
# Usage: deploy/certs.sh [OUT_DIR] [--address ROLE=ADDR]... [--ca-dir DIR] [--force]   (default OUT_DIR: runs/certs)
# Keeps every existing file unless --force: re-running never rotates keys under a running lab.
# Each leaf: CN = the role (the ACL's subject, deploy/lab-local/router.json5), SAN = DNS:<role>, DNS:localhost,
# IP:127.0.0.1 and every --address given for the role (an IP address or a DNS name: a client checks the router's
# certificate against the address it connects to, e.g. --address router=192.168.10.1), usable as TLS server and
# client. --ca-dir keeps the CA (lab-ca.key, lab-ca.pem) in another directory, e.g. offline storage, so OUT_DIR
# holds only what the hosts get: lab-ca.pem and each role's .pem/.key (give each host its own pair only).
set -euo pipefail

ROLES=(router operator-station estimator-box perception-box robot-host coordinator-host recorder)
DAYS=825  # the longest validity rustls/webpki clients accept without complaint for leaf certificates

out="runs/certs"
ca_dir=""
force=0
declare -A extra=()
while (($#)); do
  case "$1" in
    --force) force=1 ;;
    --address|--ca-dir)
      (($# >= 2)) || { echo "certs.sh: $1 needs a value" >&2; exit 2; }
      if [[ $1 == --ca-dir ]]; then ca_dir="$2"; else
        role="${2%%=*}" addr="${2#*=}"
        [[ $2 == *=* && -n $role && -n $addr && " ${ROLES[*]} " == *" $role "* ]] || {
          echo "certs.sh: --address takes ROLE=ADDR with ROLE one of: ${ROLES[*]} (got '$2')" >&2; exit 2; }
        [[ $addr =~ ^[0-9.]+$ || $addr == *:* ]] && san="IP:$addr" || san="DNS:$addr"
        extra[$role]+=",$san"
      fi
      shift ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    -*) echo "certs.sh: unknown option $1" >&2; exit 2 ;;
    *) out="$1" ;;
  esac
  shift
done
command -v openssl >/dev/null || { echo "certs.sh: openssl not found on PATH" >&2; exit 1; }
umask 077  # private keys readable by their owner only, and the directory holding them (created below) too
mkdir -p "$out"
ca_dir="${ca_dir:-$out}"
mkdir -p "$ca_dir"

new_key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

ca_key="$ca_dir/lab-ca.key"
ca="$ca_dir/lab-ca.pem"
if [[ $force == 1 || ! -s $ca || ! -s $ca_key ]]; then
  new_key "$ca_key"
  openssl req -x509 -new -key "$ca_key" -sha256 -days 3650 -subj "/O=ASA lab/CN=ASA lab CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$ca"
  force=1  # a new CA invalidates every leaf signed by the old one
  echo "certs.sh: created lab CA $ca"
fi

for role in "${ROLES[@]}"; do
  key="$out/$role.key"
  crt="$out/$role.pem"
  if [[ $force == 0 && -s $key && -s $crt ]]; then
    continue
  fi
  new_key "$key"
  ext="$(mktemp)"
  cat >"$ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:$role,DNS:localhost,IP:127.0.0.1${extra[$role]:-}
EXT
  openssl req -new -key "$key" -subj "/O=ASA lab/CN=$role" -out "$out/$role.csr"
  openssl x509 -req -in "$out/$role.csr" -CA "$ca" -CAkey "$ca_key" -CAcreateserial -CAserial "$ca_dir/lab-ca.srl" \
    -sha256 -days "$DAYS" -extfile "$ext" -out "$crt" 2>/dev/null
  rm -f "$out/$role.csr" "$ext"
  echo "certs.sh: created $crt (CN=$role)"
done
[[ $ca_dir == "$out" ]] || cp "$ca" "$out/lab-ca.pem"  # the hosts verify against the CA certificate only
chmod 644 "$ca" "$out"/*.pem
echo "certs.sh: certificates in $out (CA: $ca)"
