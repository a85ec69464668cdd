#!/usr/bin/env bash
# Makes a certificate authority and one certificate per host for gcnloc-bridge's TLS links
# (docs/deployment.md, "Security"):
#
#   scripts/make-certs.sh DIR NAME[=SAN,SAN...] ...
#
# writes DIR/ca.pem (the authority's certificate: give it to every host as --tls-ca),
# DIR/ca.key (its key: keep it off the robot, it signs new hosts), and for each NAME
# DIR/NAME.pem and DIR/NAME.key (that host's certificate and PKCS#8 key: --tls-cert and
# --tls-key). Every certificate names NAME, localhost and 127.0.0.1; add the addresses or host
# names the other side connects to, e.g. `host-a=IP:192.168.1.20,DNS:camera.local`. Keys are
# ECDSA P-256, certificates valid for 825 days. An existing DIR/ca.pem and ca.key are kept (new
# hosts join the same authority); an existing host certificate is made anew. Needs openssl.
set -euo pipefail
if [ $# -lt 2 ] || [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then
  sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'
  [ $# -ge 2 ] || exit 2
  exit 0
fi
command -v openssl >/dev/null || { echo "make-certs.sh: needs openssl (apt install openssl)" >&2; exit 1; }
dir="$1"
shift
umask 077
mkdir -p "$dir"
days=825

if [ ! -s "$dir/ca.pem" ] || [ ! -s "$dir/ca.key" ]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/ca.key" 2>/dev/null
  openssl req -x509 -new -key "$dir/ca.key" -sha256 -days "$days" -subj "/CN=gcnloc test CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$dir/ca.pem"
  echo "make-certs.sh: made the authority $dir/ca.pem" >&2
fi

for spec in "$@"; do
  name="${spec%%=*}"
  extra=""
  [ "$spec" != "$name" ] && extra=",${spec#*=}"
  case "$name" in
    ''|*/*|.*) echo "make-certs.sh: bad host name '$name'" >&2; exit 2 ;;
  esac
  san="DNS:$name,DNS:localhost,IP:127.0.0.1$extra"
  ext="$(mktemp)"
  printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' "$san" > "$ext"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/$name.key" 2>/dev/null
  openssl req -new -key "$dir/$name.key" -subj "/CN=$name" -out "$dir/$name.csr"
  openssl x509 -req -in "$dir/$name.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" -CAcreateserial \
    -days "$days" -sha256 -extfile "$ext" -out "$dir/$name.pem" 2>/dev/null
  rm -f "$ext" "$dir/$name.csr"
  echo "make-certs.sh: made $dir/$name.pem and $dir/$name.key ($san)" >&2
done
