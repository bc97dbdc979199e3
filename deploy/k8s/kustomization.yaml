# kubectl apply -k deploy/k8s   (after creating the Secrets and filling the weights volume: deploy/README.md)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: pfnn
labels:
  - pairs:
      app.kubernetes.io/part-of: pfnn-locomotion
    includeSelectors: false
resources:
  - namespace.yaml
  - weights-pvc.yaml
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
  - networkpolicy.yaml
images:
  - name: pfnn-locomotion
    newName: registry.example.com/pfnn-locomotion   # where CI pushes the image built from deploy/Dockerfile
    newTag: "0.1.0"
