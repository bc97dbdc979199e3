# The gRPC service, N stateless replicas. Sizing and rollout: deploy/README.md.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: pfnn-locomotion
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
spec:
  # no `replicas:` here: the HorizontalPodAutoscaler owns the count (2 to 10), and a re-apply must not reset it
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: pfnn-locomotion
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1                   # start one new pod, wait until it is Ready (models loaded) ...
      maxUnavailable: 0             # ... before draining an old one: capacity never drops
  template:
    metadata:
      labels:
        app.kubernetes.io/name: pfnn-locomotion
        app.kubernetes.io/component: server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false
      # > preStop (5 s) + the server's drain of in-flight Animate calls (up to its request deadline)
      terminationGracePeriodSeconds: 90
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: pfnn-locomotion
              app.kubernetes.io/component: server
      containers:
        - name: server
          image: pfnn-locomotion
          imagePullPolicy: IfNotPresent
          args:
            - serve
            - --host=0.0.0.0
            - --port=50051
            - --tls-cert=/run/secrets/pfnn/tls.crt
            - --tls-key=/run/secrets/pfnn/tls.key
            - --token-file=/run/secrets/pfnn/token
            - --max-concurrent=4
            - --metrics-port=9100
            - --metrics-host=0.0.0.0
            # Prometheus scrapes the pod IP: metrics are plain HTTP without a token, so serve requires
            # --insecure for them; the NetworkPolicy admits only the monitoring namespace to port 9100.
            # The serving port still refuses to start without TLS and the token (tested).
            - --insecure
            - --terrain-cache-mb=256    # beside the memory budget (70% of the 2 GiB limit) it must fit
            - --health-port=50052
          env:
            - name: PFNN_WEIGHTS
              value: /weights
            - name: PFNN_CACHE
              value: /cache
            - name: PFNN_THREADS        # onnxruntime threads: the CPU limit, not the node's core count
              value: "2"
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: health
              containerPort: 50052
              protocol: TCP
            - name: metrics
              containerPort: 9100
              protocol: TCP
          # Native gRPC probes (grpc.health.v1). The kubelet speaks plaintext gRPC, so they go to the
          # health-only port (no data, no token); clients use the TLS port.
          startupProbe:                 # the first start exports the ONNX models into /cache
            grpc:
              port: 50052
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 60        # up to 5 minutes
          readinessProbe:
            grpc:
              port: 50052
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50052
            periodSeconds: 15
            timeoutSeconds: 5
            failureThreshold: 4
          lifecycle:
            preStop:                    # let the endpoint removal reach proxies and clients before draining
              exec:
                command: ["sleep", "5"]
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
              ephemeral-storage: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: weights
              mountPath: /weights
              subPath: data
              readOnly: true
            - name: secrets
              mountPath: /run/secrets/pfnn
              readOnly: true
            - name: cache
              mountPath: /cache
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: weights
          persistentVolumeClaim:
            claimName: pfnn-weights
            readOnly: true
        - name: secrets
          projected:
            defaultMode: 0440           # group-readable: fsGroup 10001
            sources:
              - secret:
                  name: pfnn-tls        # kubernetes.io/tls: tls.crt, tls.key (cert-manager or kubectl)
                  items:
                    - {key: tls.crt, path: tls.crt}
                    - {key: tls.key, path: tls.key}
              - secret:
                  name: pfnn-token      # Opaque: token
                  items:
                    - {key: token, path: token}
        - name: cache                   # ONNX exports, keyed by the weights' hash; rebuilt on a new pod
          emptyDir:
            sizeLimit: 1Gi
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 64Mi
