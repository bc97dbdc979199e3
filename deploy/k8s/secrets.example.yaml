# NOT applied by kustomization.yaml: an example of the two Secrets the Deployment mounts. Prefer:
#   kubectl -n pfnn create secret tls pfnn-tls --cert=server.crt --key=server.key
#   kubectl -n pfnn create secret generic pfnn-token --from-literal=token="$(openssl rand -hex 32)"
# or a cert-manager Certificate with secretName: pfnn-tls. Never commit real values.
apiVersion: v1
kind: Secret
metadata:
  name: pfnn-tls
  namespace: pfnn
type: kubernetes.io/tls
stringData:
  tls.crt: |
    -----BEGIN CERTIFICATE-----
    REPLACE-ME
    -----END CERTIFICATE-----
  tls.key: |
    -----BEGIN PRIVATE KEY-----
    REPLACE-ME
    -----END PRIVATE KEY-----
---
apiVersion: v1
kind: Secret
metadata:
  name: pfnn-token
  namespace: pfnn
type: Opaque
stringData:
  token: REPLACE-ME-with-a-long-random-string
