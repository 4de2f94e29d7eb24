#!/bin/sh
# A development CA and a server certificate for "localhost" / 127.0.0.1, for service-tls.json5.
# Use your own PKI in production. Usage: ./make-dev-certs.sh [OUT_DIR] (default: ./tls)
set -eu
out="${1:-tls}"
mkdir -p "$out"
cd "$out"
openssl req -x509 -newkey rsa:2048 -nodes -days 365 -subj "/CN=neuroplan dev CA" \
    -keyout ca-key.pem -out ca.pem 2>/dev/null
openssl req -newkey rsa:2048 -nodes -subj "/CN=localhost" \
    -keyout server-key.pem -out server.csr 2>/dev/null
printf "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n" > server.ext
openssl x509 -req -in server.csr -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 365 \
    -extfile server.ext -out server-cert.pem 2>/dev/null
rm -f server.csr server.ext ca.srl
echo "wrote $(pwd)/ca.pem, server-cert.pem, server-key.pem"
