#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Makes a throwaway certificate authority and the certificates the TLS and
# mTLS tests use, in DIR (created; the keys are readable by their owner
# only). Not for production: the keys are unencrypted and live one day.
#
#   tests/tls/make-certs.sh DIR
#
# DIR/ca.pem                   the CA that signed the rest
# DIR/server.pem, server.key   for localhost and 127.0.0.1
# DIR/client.pem, client.key   a client certificate the CA signed
# DIR/rogue-client.pem, .key   a client certificate another CA signed
set -euo pipefail
dir=${1:?usage: make-certs.sh DIR}
mkdir -p "$dir"
cd "$dir"
umask 077
days=1
curve=(-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes)

authority() {  # NAME SUBJECT
  openssl req -x509 "${curve[@]}" -days "$days" -subj "$2" \
    -keyout "$1.key" -out "$1.pem" \
    -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
}

leaf() {  # NAME SUBJECT CA EXTENSIONS
  openssl req "${curve[@]}" -subj "$2" -keyout "$1.key" -out "$1.csr" 2>/dev/null
  printf '%s\n' "$4" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA "$3.pem" -CAkey "$3.key" -CAcreateserial \
    -days "$days" -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}

authority ca "/CN=diverlink test CA"
authority rogue-ca "/CN=someone else's CA"
leaf server "/CN=localhost" ca \
  "subjectAltName=DNS:localhost,IP:127.0.0.1
extendedKeyUsage=serverAuth"
leaf client "/CN=diverlink test client" ca "extendedKeyUsage=clientAuth"
leaf rogue-client "/CN=rogue client" rogue-ca "extendedKeyUsage=clientAuth"
chmod 644 ./*.pem
echo "make-certs: CA and certificates in $dir"
