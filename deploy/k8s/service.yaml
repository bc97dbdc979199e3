# Two ways in (deploy/README.md, "Load balancing gRPC"):
#  - pfnn-locomotion: a ClusterIP for an L7 proxy / mesh / gRPC-aware ingress that balances per request.
#    Plain kube-proxy balances per TCP connection, and a gRPC channel is one long-lived connection.
#  - pfnn-locomotion-headless: one DNS A record per Ready pod, for clients that balance themselves
#    (target "dns:///pfnn-locomotion-headless.pfnn.svc.cluster.local:50051" with the round_robin policy).
apiVersion: v1
kind: Service
metadata:
  name: pfnn-locomotion
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc              # tells ingress controllers / meshes to speak HTTP/2 gRPC upstream
---
apiVersion: v1
kind: Service
metadata:
  name: pfnn-locomotion-headless
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
