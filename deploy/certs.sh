#!/usr/bin/env bash
# A lab CA and one certificate + key per host role, for Zenoh TLS with mutual authentication.
# Usage: deploy/certs.sh [OUT_DIR] [--address ROLE=ADDR]... [--ca-dir DIR] [--force]   (default OUT_DIR: runs/certs)
# Keeps every existing file unless --force: re-running never rotates keys under a running lab. An --address a
# role's certificate lacks re-issues that certificate alone (by the same CA, keeping its other names); IPv6
# addresses must be written as openssl prints them (FE80:0:0:0:0:0:0:1). Needs bash ≥ 4 and openssl.
# Each leaf: CN = the role (the ACL's subject, deploy/lab-local/router.json5), SAN = DNS:<role>, DNS:localhost,
# IP:127.0.0.1 and every --address given for the role (an IP address or a DNS name: a client checks the router's
# certificate against the address it connects to, e.g. --address router=192.168.10.1), usable as TLS server and
# client. --ca-dir keeps the CA (lab-ca.key, lab-ca.pem) in another directory, e.g. offline storage, so OUT_DIR
# holds only what the hosts get: lab-ca.pem and each role's .pem/.key (give each host its own pair only).
set -euo pipefail

ROLES=(router operator-station estimator-box perception-box robot-host coordinator-host recorder sim)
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
        role="${2%%=*}" addr="${2#*=}" known=0
        for r in "${ROLES[@]}"; do [[ $r == "$role" ]] && known=1; done
        if [[ $2 != *=* || $known == 0 ]]; then
          echo "certs.sh: --address takes ROLE=ADDR with ROLE one of: ${ROLES[*]} (got '$2')" >&2; exit 2
        fi
        if [[ $addr =~ ^([0-9]{1,3})\.([0-9]{1,3})\.([0-9]{1,3})\.([0-9]{1,3})$ ]]; then
          for octet in "${BASH_REMATCH[@]:1}"; do
            ((10#$octet <= 255)) || { echo "certs.sh: --address $2: not an IPv4 address" >&2; exit 2; }
          done
          san="IP:$addr"
        elif [[ $addr =~ ^[0-9A-Fa-f:]+$ && $addr == *:*:* ]]; then
          san="IP:$addr"  # IPv6
        elif [[ $addr =~ ^[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?)*$ ]]; then
          san="DNS:$addr"
        else
          echo "certs.sh: --address $2: not an IP address or a DNS name (no port, no spaces or commas)" >&2; exit 2
        fi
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

new_key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

ca_key="$ca_dir/lab-ca.key"
ca="$ca_dir/lab-ca.pem"
if [[ $force == 0 && ( ! -s $ca || ! -s $ca_key ) ]] && compgen -G "$out/*.key" >/dev/null \
    && ! [[ $ca_dir -ef $out ]]; then
  # certificates exist but not their CA here: a mistyped or unmounted --ca-dir must not rotate the whole lab
  echo "certs.sh: $ca_dir holds no lab CA, but $out holds certificates: wrong --ca-dir?" \
    "(--force makes a new CA and re-issues every certificate)" >&2
  exit 2
fi
mkdir -p "$ca_dir"
if [[ $force == 1 || ! -s $ca || ! -s $ca_key ]]; then
  new_key "$ca_key"
  openssl req -x509 -new -key "$ca_key" -sha256 -days 3650 -subj "/O=ASA lab/CN=ASA lab CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$ca"
  force=1  # a new CA invalidates every leaf signed by the old one
  echo "certs.sh: created lab CA $ca"
fi
[[ $ca_dir -ef $out || ! -e $out/lab-ca.key ]] \
  || echo "certs.sh: warning: $out/lab-ca.key is the CA key beside the hosts' files; move it to $ca_dir" >&2

for role in "${ROLES[@]}"; do
  key="$out/$role.key"
  crt="$out/$role.pem"
  san="DNS:$role,DNS:localhost,IP:127.0.0.1"
  if [[ $force == 0 && -s $key && -s $crt ]]; then
    # the names the certificate has (openssl's "IP Address:" back to "IP:"), plus any --address it lacks
    san="$(openssl x509 -in "$crt" -noout -ext subjectAltName | tail -n +2 \
      | sed 's/^ *//; s/IP Address:/IP:/g; s/, /,/g')"
  fi
  added="" requested="${extra[$role]:-}"
  IFS=, read -ra wanted <<<"${requested#,}"
  for name in "${wanted[@]}"; do
    [[ ",$san,$added," == *",$name,"* ]] || added+=",$name"
  done
  if [[ $force == 0 && -s $key && -s $crt ]]; then
    [[ -z $added ]] && continue
    echo "certs.sh: re-issuing $crt with ${added#,} (by the same CA)"
  fi
  san+="$added"
  new_key "$key"
  ext="$(mktemp)"
  cat >"$ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$san
EXT
  openssl req -new -key "$key" -subj "/O=ASA lab/CN=$role" -out "$out/$role.csr"
  openssl x509 -req -in "$out/$role.csr" -CA "$ca" -CAkey "$ca_key" -CAcreateserial -CAserial "$ca_dir/lab-ca.srl" \
    -sha256 -days "$DAYS" -extfile "$ext" -out "$crt" 2>/dev/null
  rm -f "$out/$role.csr" "$ext"
  echo "certs.sh: created $crt (CN=$role)"
done
[[ $ca -ef $out/lab-ca.pem ]] || cp "$ca" "$out/lab-ca.pem"  # the hosts verify against the CA certificate only
chmod 644 "$ca" "$out"/*.pem
echo "certs.sh: certificates in $out (CA: $ca)"
