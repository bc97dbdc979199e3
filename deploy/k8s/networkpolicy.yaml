# Open: the gRPC port (TLS + token) and the health-only port (the kubelet's probes; most CNIs exempt
# node-local traffic anyway, and it carries no data). Metrics only to Prometheus in "monitoring".
# No egress: the server needs none (the weights come from the volume).
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: pfnn-locomotion
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: pfnn-locomotion
      app.kubernetes.io/component: server
  policyTypes: ["Ingress", "Egress"]
  ingress:
    - ports:
        - port: grpc
          protocol: TCP
        - port: health
          protocol: TCP
    - from:
        - namespaceSelector:
            matchLabels:
              kubernetes.io/metadata.name: monitoring
      ports:
        - port: metrics
          protocol: TCP
  egress: []
