# The PFNN weights (about 117 MB), never inside the image. Fill the volume once, read-only afterwards:
#   kubectl apply -k deploy/k8s && kubectl -n pfnn apply -f deploy/k8s/jobs/weights-fetch-job.yaml
# or copy a verified local copy into it (deploy/README.md). Any ReadWriteMany storage class
# (NFS, CephFS, a cloud file store) lets every replica on every node mount it; on one node ReadWriteOnce will do.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: pfnn-weights
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: weights
spec:
  # written once by the fetch Job, then mounted readOnly by every replica on any node
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 1Gi
